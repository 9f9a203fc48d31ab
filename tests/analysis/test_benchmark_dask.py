"""The benchmark on a real Dask cluster: the same verdicts as the local run, case for case."""

from __future__ import annotations

import numpy as np
import pytest

from dipcontrol.analysis import benchmark as bm
from dipcontrol.analysis.benchmark_runs import run_cases
from dipcontrol.control.presets import controller_preset
from dipcontrol.io.controller_spec import build_controller
from dipcontrol.model.params import Params
from dipcontrol.model.plant import DoublePendulumCart

distributed = pytest.importorskip(
    "distributed", reason="the cluster extra (dask distributed) is not installed"
)

PARAMS = Params.preset("habib-ayankoso")


def _verdicts(units):
    return {int(i): (bool(p), s) for u in units for i, p, s in zip(u.index, u.passed, u.status, strict=True)}


@pytest.mark.slow
def test_a_local_cluster_gives_the_local_verdicts():
    model = DoublePendulumCart(PARAMS).linearize()
    lqr = controller_preset("report", model)  # batch kernel, one unit per criterion
    lqg = build_controller(  # exact loop, one unit per case
        {
            "type": "lqg",
            "Q": [1e4, 1, 1e3, 1, 1e3, 1],
            "R": 1.0,
            "W": [1e-2] * 6,
            "V": [1e-6, 1e-4, 1e-4],
            "sample_time": 0.002,
        },
        model,
    )
    cases = bm.reduced_cases(2, 2, 2)
    # the exact loop: one case of each of three criteria (one work unit a case)
    few = [next(c for c in cases if c.criterion == name) for name in ("model", "delay", "pushes")]
    local = {
        "lqr": _verdicts(run_cases(lqr, cases, "balance", PARAMS)),
        "lqg": _verdicts(run_cases(lqg, few, "balance", PARAMS)),
    }
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        scheduler_port=0,  # ports the OS picks: another run beside this one holds 8787
        dashboard_address=":0",  # the HTTP server starts even without a dashboard
        death_timeout=120,
    ) as cluster:
        remote = {
            "lqr": _verdicts(run_cases(lqr, cases, "balance", PARAMS, scheduler=cluster.scheduler_address)),
            "lqg": _verdicts(run_cases(lqg, few, "balance", PARAMS, scheduler=cluster.scheduler_address)),
        }
    assert remote == local
    assert len(local["lqr"]) == len(cases) and len(local["lqg"]) == len(few)
    passed = np.array([v[0] for v in local["lqr"].values()])
    assert passed.any() and not passed.all()
