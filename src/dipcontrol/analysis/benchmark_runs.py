"""Where the benchmark's cases run: the batch kernel, the exact loop, or a Dask cluster.

Every case's rig is one :class:`~dipcontrol.sim.rig.RigEffects` (:func:`case_effects`: sensor
noise with finite-difference velocities, delay, force noise, the response law, pushes). A
controller whose :meth:`~dipcontrol.control.contract.Controller.linear_law` is an affine law
(LQR, DLQR, a plain gain, TVLQR) runs every case on the batch kernel
(:func:`dipcontrol.sim.batch.simulate_batch`, one call per criterion, the cases' effects
stacked); any other controller (an estimator in the loop, NMPC) runs each case on the exact
fixed-step loop (:func:`dipcontrol.simulate`) with the same effects value, so that both paths
give the same verdicts (a test checks every criterion's sample).

``scheduler`` sends the same work units (one per criterion on the batch path, one per case on
the exact one) to a Dask distributed cluster (``distributed.Client``); every case's seed comes
from its index, so the verdicts do not depend on where it ran.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from dipcontrol.analysis.benchmark import (
    CRITERIA,
    DT,
    SAMPLE_TIME,
    T_FINAL,
    U_MAX,
    X_MAX,
    Case,
    CaseSetup,
    case_setup,
    in_success_box,
    start_state,
)
from dipcontrol.control.contract import Controller
from dipcontrol.errors import ConfigError
from dipcontrol.model.params import Params
from dipcontrol.model.plant import plant_for
from dipcontrol.sim import RigEffects, simulate
from dipcontrol.sim.outcome import FAILURES

EXACT_WALL_TIME = 600.0
"""Wall-time budget of one exact case, s (an NMPC case solves 500 QPs or NLPs)."""


@dataclass(frozen=True)
class Verdicts:
    """The outcome of cases: ``index`` (n,) their suite indices, ``passed`` (n,) bool,
    ``status`` (n,) the run's status, ``x_final`` (n, 2N+2) the state at the end, ``engine``
    ("batch" or "exact") and the ``seconds`` the work unit took."""

    index: np.ndarray
    passed: np.ndarray
    status: tuple[str, ...]
    x_final: np.ndarray
    engine: str
    seconds: float


def loop_period(controller: Controller) -> float:
    """The controller period of every case, s: the controller's own, else :data:`SAMPLE_TIME`."""
    return controller.sample_time or SAMPLE_TIME


def uses_batch(controller: Controller) -> bool:
    """Whether the controller's cases run on the batch kernel (it is an affine law)."""
    return controller.linear_law() is not None


def case_effects(case: Case, setup: CaseSetup, Ts: float) -> RigEffects:
    """The rig effects of ``case`` (its :func:`case_setup` ``setup``) at controller period Ts (s)."""
    return RigEffects(
        sample_time=Ts,
        noise_std=setup.noise_std,
        seed=case.seed,
        delay=setup.delay,
        force_noise_std=setup.force_noise_std,
        response=setup.response,
        pushes=tuple(map(tuple, setup.pushes)),
    )


def run_batch(controller: Controller, cases: list[Case], task: str, params: Params) -> Verdicts:
    """Run ``cases`` (one criterion or several) on the batch kernel in one call."""
    from dipcontrol.sim.batch import COMPLETED, STATUS_NAMES, BatchEffects, BatchLimits, simulate_batch

    clock = time.perf_counter()
    law = controller.linear_law()
    if law is None:
        raise ConfigError(f"controller {controller.name!r} is no affine law; run its cases on the exact loop")
    Ts = loop_period(controller)
    setups = [case_setup(c, params, task) for c in cases]
    res = simulate_batch(
        np.array([s.params.as_tuple() for s in setups]),
        law,
        start_state(task, params.n_links),
        T_FINAL,
        dt=DT,
        effects=BatchEffects.of([case_effects(c, s, Ts) for c, s in zip(cases, setups, strict=True)]),
        limits=BatchLimits(u_max=U_MAX, x_max=X_MAX, fall_angle=np.inf),
    )
    passed = (res.status == COMPLETED) & in_success_box(res.x_final)
    return Verdicts(
        np.array([c.index for c in cases]),
        passed,
        tuple(STATUS_NAMES[s] for s in res.status),
        res.x_final,
        "batch",
        time.perf_counter() - clock,
    )


def run_exact(controller: Controller, case: Case, task: str, params: Params, dt_out: float = 0.01) -> Any:
    """Run one case on the exact fixed-step loop; returns the :class:`~dipcontrol.sim.Trajectory`."""
    s = case_setup(case, params, task)
    return simulate(
        plant_for(s.params),
        controller,
        start_state(task, params.n_links),
        T_FINAL,
        u_max=U_MAX,
        x_max=X_MAX,
        fall_angle=None,
        effects=case_effects(case, s, loop_period(controller)),
        dt=DT,
        dt_out=dt_out,
        max_wall_time=EXACT_WALL_TIME,
    )


def exact_verdicts(controller: Controller, cases: list[Case], task: str, params: Params) -> Verdicts:
    """Run ``cases`` one after the other on the exact loop."""
    clock = time.perf_counter()
    runs = [run_exact(controller, c, task, params) for c in cases]
    finals = np.array([r.x[-1] for r in runs]).reshape(len(runs), 2 * params.n_links + 2)
    ok = np.array([r.status not in FAILURES for r in runs], dtype=bool) & in_success_box(finals)
    return Verdicts(
        np.array([c.index for c in cases]),
        ok,
        tuple(r.status for r in runs),
        finals,
        "exact",
        time.perf_counter() - clock,
    )


def work_units(controller: Controller, cases: list[Case]) -> list[list[Case]]:
    """The cases in the units that run together: one per criterion on the batch kernel, one
    per case on the exact loop."""
    if uses_batch(controller):
        groups = [[c for c in cases if c.criterion == crit] for crit in CRITERIA]
        return [g for g in groups if g]
    return [[c] for c in cases]


def run_unit(controller: Controller, cases: list[Case], task: str, params: Params) -> Verdicts:
    """Run one work unit where :func:`uses_batch` sends it."""
    if uses_batch(controller):
        return run_batch(controller, cases, task, params)
    return exact_verdicts(controller, cases, task, params)


def run_cases(
    controller: Controller, cases: list[Case], task: str, params: Params, scheduler: str | None = None
) -> list[Verdicts]:
    """Run every case, here or (``scheduler``: a Dask scheduler address) on a Dask cluster.

    Returns one :class:`Verdicts` per work unit (:func:`work_units`), in order.
    """
    units = work_units(controller, cases)
    if scheduler is None:
        return [run_unit(controller, unit, task, params) for unit in units]
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - the cluster extra is in dev
        raise ConfigError("--scheduler needs Dask distributed: install dipcontrol[cluster]") from None
    try:
        client = Client(scheduler, timeout="60s")
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    with client:
        remote = client.scatter(controller, broadcast=True)
        futures = [
            client.submit(
                run_unit, remote, unit, task, params, key=f"benchmark-{unit[0].index}-{len(unit)}", pure=False
            )
            for unit in units
        ]
        return client.gather(futures)
