"""Robust tuning (objective roa): the equal-tilt region of attraction under a force limit.

The objective's batched recovery is checked against the lead's
:func:`dipcontrol.analysis.robustness.region_of_attraction` (its own grid, SciPy-designed LQR, exact
bisection on DOP853) and its settling constraint against a fixed-step :func:`simulate` run.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from _helpers import settling_from_samples

from dipcontrol.analysis.robustness import region_of_attraction
from dipcontrol.control.presets import PAPER_X0
from dipcontrol.control.state_feedback import LQR
from dipcontrol.errors import ConfigError
from dipcontrol.model.params import Params
from dipcontrol.sim import simulate
from dipcontrol.tuning.objectives import INFEASIBLE, ROA_SETTLING_MARGIN, Objective
from dipcontrol.tuning.search import roa_check, tune

pytestmark = pytest.mark.slow  # every test here runs batched ROA searches

U_MAX = 20.0
X_REF = np.array([0.1, 0, 0, 0, 0, 0])
STEP_DEG = 4.0  # the lead's grid: 21 points over +-40 deg, so the diagonal steps 4 deg
TILTS = np.deg2rad(np.arange(STEP_DEG, 40.0 + 1e-9, STEP_DEG))
CANDIDATES = [  # the course report's weights, Q = I, and two that settle within 3 s
    ([10, 1, 100, 50, 1000, 1000], 0.01),
    ([1, 1, 1, 1, 1, 1], 1.0),
    ([100, 1, 100, 1, 100, 1], 0.1),
    ([10, 1, 1, 1, 1, 1], 0.1),
]


def _weights(candidates):
    return (
        np.array([q for q, _ in candidates], dtype=float),
        np.array([r for _, r in candidates], dtype=float),
    )


@pytest.fixture(scope="module")
def lead_roa(paper_linear):
    """The lead's ROA of each candidate: 21 x 21 grid over +-40 deg, exact bisection."""
    return [
        region_of_attraction(
            Params(),
            LQR(paper_linear, q, r),
            grid=21,
            max_angle_deg=40.0,
            t_final=10.0,
            u_max=U_MAX,
            tol_deg=0.05,
        )
        for q, r in CANDIDATES
    ]


@pytest.fixture(scope="module")
def grid_scores():
    return Objective("roa", u_max=U_MAX, tilts=TILTS, bisections=0)(*_weights(CANDIDATES))


@pytest.fixture(scope="module")
def rk4_settling(paper_plant, paper_linear):
    """Settling time from the paper's start on the same RK4 with zero-order hold, s."""
    times = []
    for q, r in CANDIDATES:
        run = simulate(
            paper_plant,
            LQR(paper_linear, q, r, x_ref=X_REF),
            PAPER_X0,
            10.0,
            u_max=U_MAX,
            method="rk4",
            dt=1e-3,
            dt_out=1e-3,
        )
        times.append(settling_from_samples(run.t, run.x, X_REF, 10.0).max())
    return np.array(times)


def test_settling_constraint_matches_fixed_step_simulate(grid_scores, rk4_settling):
    s = grid_scores
    np.testing.assert_allclose(s.terms["settling_time"], rk4_settling, atol=1e-6)
    limit = 3.0 - ROA_SETTLING_MARGIN
    slow = rk4_settling >= limit
    assert slow.tolist() == [True, True, False, False]  # the report's weights settle in ~9 s
    expected_violation = np.where(slow, rk4_settling / limit - 1, 0.0)
    np.testing.assert_allclose(s.violation, expected_violation, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(s.value[slow], INFEASIBLE + expected_violation[slow], rtol=1e-12)
    assert not s.failed.any()
    assert np.isnan(s.terms["max_equal_tilt_deg"][slow]).all()  # infeasible: tilts not run


def test_grid_score_equals_the_lead_region_of_attraction(lead_roa):
    """Every candidate, feasible or not, on the lead's own diagonal."""
    # Without the settling constraint every candidate runs its tilts: take a lax start.
    lax = Objective("roa", u_max=U_MAX, tilts=TILTS, bisections=0, x0=np.zeros(6), x_ref=np.zeros(6))
    scores = lax(*_weights(CANDIDATES))
    assert (scores.violation == 0).all()
    for i, roa in enumerate(lead_roa):
        pos = roa.theta1 >= -1e-12
        diag = np.diagonal(roa.success)[pos]
        np.testing.assert_allclose(np.rad2deg(roa.theta1[pos]), np.r_[0, np.rad2deg(TILTS)])
        run = len(diag) if diag.all() else int(np.argmin(diag))
        expected = STEP_DEG * (run - 1)
        assert scores.terms["max_equal_tilt_deg"][i] == pytest.approx(expected, abs=1e-9)
        assert scores.value[i] == pytest.approx(-expected, abs=1e-9)
        # The lead's exact bisection lies inside the bracket the grid score opens.
        assert expected - 0.05 <= roa.max_equal_tilt_deg <= expected + STEP_DEG
    assert lax.plant == "nonlinear"  # roa's default plant


def test_bisected_score_approaches_the_exact_tilt(lead_roa):
    """Batched bisection (RK4, 1 ms hold) against the lead's DOP853 bisection."""
    lax = Objective("roa", u_max=U_MAX, tilts=TILTS, bisections=8, x0=np.zeros(6), x_ref=np.zeros(6))
    tilt = lax(*_weights(CANDIDATES)).terms["max_equal_tilt_deg"]
    exact = np.array([roa.max_equal_tilt_deg for roa in lead_roa])
    # tol 0.05 deg of the exact bisection, 4/256 deg of the batched one, plus the hold
    np.testing.assert_allclose(tilt, exact, atol=0.25)
    assert exact[0] > exact[2]  # the report's weights do recover more, but settle slowly


def test_roa_check_matches_the_lead_and_an_ode_run(lead_roa, paper_plant, paper_linear):
    q, r = CANDIDATES[3]
    check = roa_check(q, r, U_MAX, t_final=10.0, tilts=TILTS, tol_deg=0.05)
    assert check["max_equal_tilt_deg"] == pytest.approx(lead_roa[3].max_equal_tilt_deg, abs=0.1)
    run = simulate(
        paper_plant,
        LQR(paper_linear, q, r, x_ref=X_REF),
        PAPER_X0,
        10.0,
        u_max=U_MAX,
        rtol=1e-10,
        atol=1e-12,
        dt_out=1e-3,
    )
    expected = settling_from_samples(run.t, run.x, X_REF, 10.0)
    np.testing.assert_allclose(list(check["settling_times"].values()), expected, atol=1e-4)
    assert check["settling_time"] == pytest.approx(expected.max(), abs=1e-4)
    assert check["settles"] == (expected.max() < 3.0) and check["paper_status"] == "stabilized"
    assert check["tilts_deg"] == pytest.approx([STEP_DEG, 40.0])


def test_small_seeded_search_improves_on_its_start():
    res = tune(
        "pso",
        population=8,
        generations=4,
        seed=2,
        objective="roa",
        u_max=U_MAX,
        tilts=np.deg2rad(np.arange(2.0, 40.1, 2.0)),
        bisections=3,
    )
    best = res.history[:, 1]
    assert best[-1] < best[0] and (np.diff(best) <= 0).all()
    assert res.plant == "nonlinear" and res.feasible and res.value == best[-1]
    assert res.roa["search_tilt_deg"] == pytest.approx(-res.value)
    # The exact check of the winner agrees with the search to the batch's hold error.
    assert res.roa["max_equal_tilt_deg"] == pytest.approx(res.roa["search_tilt_deg"], abs=0.5)
    assert res.roa["settling_time"] == pytest.approx(res.terms["settling_time"], abs=0.01)
    assert res.to_dict()["roa"] == res.roa


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({}, "objective roa needs a force limit"),
        ({"u_max": U_MAX, "plant": "linear"}, "objective roa needs the nonlinear plant"),
        ({"u_max": U_MAX, "tilts": [0.2, 0.1]}, "tilts must be increasing angles > 0"),
        ({"u_max": U_MAX, "tilts": [0.0, 0.1]}, "tilts must be increasing angles > 0"),
        ({"u_max": U_MAX, "bisections": -1}, "bisections must be a whole number"),
    ],
)
def test_bad_roa_input_raises_config_error(kwargs, match):
    with pytest.raises(ConfigError, match=match) as info:
        tune("pso", population=2, generations=1, objective="roa", **kwargs)
    assert "\n" not in str(info.value)


# --- command line ---------------------------------------------------------------------


def test_cli_roa_json(tune_cli, capsys, tmp_path):
    out_dir = tmp_path / "roa"
    code, out, err = tune_cli(
        capsys,
        "--method",
        "ga",
        "--population",
        "4",
        "--generations",
        "1",
        "--objective",
        "roa",
        "--u-max",
        "20",
        "--tilt-step",
        "5",
        "--json",
        "--out",
        str(out_dir),
    )
    assert code == 0 and "generation 1/1" in err
    d = json.loads(out)
    assert d["plant"] == "nonlinear" and d["u_max"] == 20.0 and d["objective"]["name"] == "roa"
    roa = d["roa"]
    assert roa["tilts_deg"] == pytest.approx([5.0, 40.0])
    assert 0 <= roa["max_equal_tilt_deg"] <= 40 and roa["settling_time"] > 0
    assert set(roa["settling_times"]) == {"cart", "theta1", "theta2"}
    assert json.loads((out_dir / "result.json").read_text())["roa"] == roa


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--objective", "roa"], "objective roa needs a force limit"),
        (["--objective", "roa", "--u-max", "20", "--plant", "linear"], "needs the nonlinear plant"),
        (["--objective", "roa", "--u-max", "20", "--tilt-step", "0"], "--tilt-step must be > 0"),
        (["--objective", "roa", "--u-max", "20", "--tilt-max", "0.5"], "at least one step"),
        (["--tilt-step", "2"], "--tilt-max and --tilt-step go with --objective roa"),
    ],
)
def test_cli_roa_bad_input_exit_2_one_line(tune_cli, capsys, tmp_path, args, match):
    out_dir = tmp_path / "never"
    code, out, err = tune_cli(capsys, "--method", "pso", *args, "--out", str(out_dir))
    assert code == 2 and out == ""
    assert err.startswith("error: ") and err.count("\n") == 1 and match in err
    assert not out_dir.exists()
