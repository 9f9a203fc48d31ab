"""The robustness benchmark on any number of links: the double's suite unchanged, the suite of
N links by its rule, and the cart-pole's and the triple's balance task scored."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dipcontrol.analysis import benchmark as bm
from dipcontrol.analysis.benchmark_runs import exact_verdicts, run_batch, run_cases
from dipcontrol.cli import main
from dipcontrol.control.presets import controller_preset
from dipcontrol.model.params import Params, param_names
from dipcontrol.model.plant import plant_for

CARTPOLE = Params.preset("cartpole")

# The double's suite as the issue states it, written out by hand: (criterion, parameter, low,
# high, levels, repetitions).
DOUBLE_TABLE = [
    *(("model", p, 0.75, 1.25, 21, 1) for p in ("M", "m1", "m2", "l1", "l2", "J1", "J2")),
    ("model", "L1", 0.9, 1.1, 21, 1),
    ("model", "b0", 0.0, 2.0, 21, 1),
    ("model", "b1", 0.0, 0.05, 21, 1),
    ("model", "b2", 0.0, 0.05, 21, 1),
    (
        "sensor_noise",
        "sensor noise std (x, theta1, theta2) = level x (1 mm, 10 mrad, 10 mrad)",
        0.0,
        1.0,
        21,
        10,
    ),
    ("force_noise", "force noise std", 0.0, 2.0, 21, 10),
    ("response", "k of u = u_prev + k (u_des - u_prev)", 0.1, 2.0, 21, 1),
    ("delay", "measurement delay", 0.0, 0.04, 21, 1),
    ("pushes", "push profile", 0.0, 49.0, 50, 1),
]


def test_the_doubles_case_list_is_the_issues_table():
    expected = [
        (crit, name, float(level), rep)
        for crit, name, low, high, n, reps in DOUBLE_TABLE
        for level in np.linspace(low, high, n)
        for rep in range(reps)
    ]
    for cases in (bm.suite_cases(), bm.suite_cases(2)):
        assert [(c.criterion, c.parameter, c.level, c.repetition) for c in cases] == expected
        assert [c.seed for c in cases] == list(range(743))
    assert bm.suite(2) == bm.SUITE and bm.seed_rule(2).endswith("(0..742)")
    assert bm.reduced_cases(3, 2, 4) == bm.reduced_cases(3, 2, 4, n_links=2)
    tilt = np.deg2rad(3.0)
    np.testing.assert_array_equal(bm.start_state("balance"), [0, 0, tilt, 0, tilt, 0])
    np.testing.assert_array_equal(bm.start_state("swingup", 2), [0, 0, np.pi, 0, np.pi, 0])
    assert bm.sensor_noise_max(2) == (1e-3, 1e-2, 1e-2)


@pytest.mark.parametrize(
    ("n_links", "model"),
    [
        (1, ["M", "m1", "l1", "J1", "b0", "b1"]),
        (3, ["M", "m1", "m2", "m3", "l1", "l2", "l3", "J1", "J2", "J3", "L1", "L2", "b0", "b1", "b2", "b3"]),
    ],
)
def test_the_suite_of_n_links_follows_its_rule(n_links, model):
    rows = bm.suite(n_links)
    assert [s.parameter for s in rows if s.criterion == "model"] == model
    assert len(bm.suite_cases(n_links)) == 21 * len(model) + 420 + 21 + 21 + 50
    params = CARTPOLE if n_links == 1 else Params.preset("triple")
    case = next(c for c in bm.suite_cases(n_links) if c.criterion == "sensor_noise" and c.level == 1.0)
    assert case.parameter.startswith("sensor noise std (x, theta1")
    assert bm.case_setup(case, params, "balance").noise_std == (1e-3, *(1e-2,) * n_links)
    # every model sweep changes the parameter it names, and only that one
    for c in bm.suite_cases(n_links):
        if c.criterion == "model" and c.level not in (1.0, 0.0):
            plant = bm.case_setup(c, params, "balance").params
            changed = [k for k in param_names(n_links) if getattr(plant, k) != getattr(params, k)]
            assert changed in ([c.parameter], []), (c, changed)
    x0 = bm.start_state("balance", n_links)
    assert x0.shape == (2 * n_links + 2,) and np.all(x0[2::2] == bm.BALANCE_TILT) and not x0[1::2].any()
    targets = {int(bm.push_profile(seed, "balance", n_links)[0, 2]) for seed in range(60)}
    assert targets == set(range(n_links + 1))


def test_the_success_box_holds_every_link():
    up = np.zeros(8)
    assert bm.in_success_box(up)
    for j in range(2, 8):
        out = up.copy()
        out[j] = 0.1 if j % 2 == 0 else 1.0
        assert bm.in_success_box(out)  # the edge is inside
        out[j] *= 1.001
        assert not bm.in_success_box(out), j
    assert bm.in_success_box(np.array([0.0, 0.0, 2 * np.pi, 0.0]))  # one link, wound once


@pytest.mark.slow
def test_the_cartpole_balances_a_reduced_suite_on_the_batch_kernel():
    lqr = controller_preset("report", plant_for(CARTPOLE).linearize())
    cases = bm.reduced_cases(2, 2, 2, n_links=1)
    assert len(cases) == 6 * 2 + 2 * 2 * 2 + 2 + 2 + 2
    units = run_cases(lqr, cases, "balance", CARTPOLE)
    assert {u.engine for u in units} == {"batch"} and sum(len(u.index) for u in units) == len(cases)
    passed = np.concatenate([u.passed for u in units])
    assert all(u.x_final.shape[1] == 4 for u in units)
    scores = bm.criterion_scores(cases, passed)
    assert set(scores) == set(bm.CRITERIA) and bm.robustness_score(scores) > 0
    assert scores["model"] == 1.0  # the ends of every +-25 % sweep stay balanced
    # the exact loop (a pushed closed-form chain) gives the kernel's verdicts on a sample
    sample = [next(c for c in reversed(cases) if c.criterion == name) for name in ("pushes", "model")]
    batch, exact = (
        run_batch(lqr, sample, "balance", CARTPOLE),
        exact_verdicts(lqr, sample, "balance", CARTPOLE),
    )
    np.testing.assert_array_equal(batch.passed, exact.passed)
    np.testing.assert_allclose(batch.x_final, exact.x_final, rtol=0, atol=1e-6)


@pytest.mark.parametrize("preset", ["cartpole", "triple"])
def test_the_benchmark_command_scores_the_balance_task_of_n_links(tmp_path, capsys, preset):
    out = tmp_path / preset
    code = main(
        ["benchmark", "--task", "balance", "--preset", preset, "--reduced", "2", "1", "2", "--out", str(out)]
    )
    assert code == 0
    doc = json.loads((out / "benchmark.json").read_text(encoding="utf-8"))
    n = Params.preset(preset).n_links
    assert doc["suite"]["cases"] == len(bm.reduced_cases(2, 1, 2, n_links=n)) == 2 * (5 * n + 1) + 10
    assert doc["engine"] == "batch" and doc["robustness_score"] > 0 and not doc["suite"]["full"]
    assert doc["suite"]["seed_rule"].endswith(f"(0..{len(bm.suite_cases(n)) - 1})")
    assert {c["seed"] for c in doc["cases"]} == {c.index for c in bm.reduced_cases(2, 1, 2, n_links=n)}
    assert doc["performance"]["nominal_success"] and doc["performance"]["score"] > 0


def test_cartpole_swingup_with_the_ekf_is_sized_for_one_link_and_the_ensemble_refuses():
    """The benchmark's EKF for the single filters N + 1 = 2 channels with the single's process
    noise; the ensemble plan (which samples the double's J1, J2, l1, l2, b2) refuses N != 2."""
    from dipcontrol.errors import ConfigError
    from dipcontrol.estimation.ekf import default_process_noise
    from dipcontrol.workflows.benchmark import EKF_NOISE, benchmark_controller

    with pytest.raises(ConfigError, match=r"--ensemble .* 1 link"):
        benchmark_controller("swingup", CARTPOLE, swingup={"T": 2.0, "ensemble": 10.0})
    law = benchmark_controller("swingup", CARTPOLE, swingup={"T": 2.0, "starts": 1, "estimator": "ekf"})
    np.testing.assert_array_equal(law.estimator.V, np.diag(np.square([EKF_NOISE[0], EKF_NOISE[1]])))
    np.testing.assert_array_equal(np.diag(law.estimator.W), default_process_noise(1))
