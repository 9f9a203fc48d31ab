"""Region of attraction and Monte Carlo: batch results against the exact simulator."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dipcontrol import DoublePendulumCart, Params
from dipcontrol.analysis.equal_tilt import exact_recovers
from dipcontrol.analysis.robustness import monte_carlo, region_of_attraction, sample_params
from dipcontrol.cli import main
from dipcontrol.control.presets import controller_preset
from dipcontrol.control.state_feedback import StateFeedback
from dipcontrol.control.time_varying import TimeVaryingFeedback
from dipcontrol.errors import ConfigError
from dipcontrol.sim import RigEffects, simulate
from dipcontrol.sim.outcome import recovered


@pytest.fixture(scope="module")
def roa(paper_linear_module):
    ctrl = controller_preset("paper-poles", paper_linear_module)
    return region_of_attraction(Params(), ctrl, grid=21, max_angle_deg=20, t_final=5.0, u_max=20.0)


@pytest.fixture(scope="module")
def paper_linear_module():
    return DoublePendulumCart(Params()).linearize()


def test_batch_grid_agrees_with_exact_simulate(roa, paper_plant, rng):
    ctrl = controller_preset("paper-poles", paper_plant.linearize()).with_setpoint(np.zeros(6))
    idx = rng.choice(roa.grid * roa.grid, size=25, replace=False)
    for k in idx:
        i, j = divmod(int(k), roa.grid)
        x0 = [0, 0, roa.theta1[i], 0, roa.theta2[j], 0]
        traj = simulate(paper_plant, ctrl, x0, roa.t_final, u_max=20.0, dt_out=0.5)
        ok = recovered(traj.x[-1:], np.array([traj.status in ("stabilized", "not_settled")]), np.zeros(6))[0]
        assert ok == roa.success[i, j], (np.rad2deg(roa.theta1[i]), np.rad2deg(roa.theta2[j]))


def test_largest_equal_tilt_is_a_boundary_of_the_exact_simulator(roa, paper_plant):
    ctrl = controller_preset("paper-poles", paper_plant.linearize()).with_setpoint(np.zeros(6))
    a = np.deg2rad(roa.max_equal_tilt_deg)
    assert 0 < roa.max_equal_tilt_deg < 20
    assert exact_recovers(Params(), ctrl, a, roa.t_final, 20.0, None)
    assert not exact_recovers(Params(), ctrl, a + np.deg2rad(0.02), roa.t_final, 20.0, None)
    # the grid diagonal agrees with the bisected value
    diag = np.rad2deg(roa.theta1)[np.diagonal(roa.success)]
    assert diag.max() <= roa.max_equal_tilt_deg + 1e-9
    d = roa.to_dict()
    assert set(d) >= {"controller", "u_max", "max_equal_tilt_deg", "success_fraction", "grid", "seconds"}


@pytest.mark.slow
def test_force_limit_shrinks_the_region(paper_linear_module):
    ctrl = controller_preset("paper-poles", paper_linear_module)
    free = region_of_attraction(Params(), ctrl, grid=11, max_angle_deg=20, t_final=5.0)
    limited = region_of_attraction(Params(), ctrl, grid=11, max_angle_deg=20, t_final=5.0, u_max=10)
    assert limited.max_equal_tilt_deg < free.max_equal_tilt_deg
    assert np.all(free.success[limited.success])


def test_monte_carlo_seeded_and_sane(paper_linear_module):
    ctrl = controller_preset("paper-poles", paper_linear_module, x_ref=[0.1, 0, 0, 0, 0, 0])
    a = monte_carlo(Params(), ctrl, samples=50, spread=0.05, seed=7)
    b = monte_carlo(Params(), ctrl, samples=50, spread=0.05, seed=7)
    np.testing.assert_array_equal(a.success, b.success)
    np.testing.assert_array_equal(a.params, b.params)
    nominal = monte_carlo(Params(), ctrl, samples=3, spread=0.0, seed=1)
    assert nominal.success.all()
    ref = simulate(DoublePendulumCart(Params()), ctrl, [0, 0, np.deg2rad(5), 0, np.deg2rad(5), 0], 5.0)
    assert nominal.peak_force[0] == pytest.approx(np.abs(ref.u).max(), rel=1e-3)
    assert 0 < a.success_rate <= 1


def test_sample_params_within_spread():
    rows = sample_params(Params(), 500, 0.1, 3)
    base = np.array(Params().as_tuple())
    ratio = rows[:, :9] / base[:9]
    assert ratio.min() >= 0.9 and ratio.max() <= 1.1 and ratio.std() > 0.04
    np.testing.assert_array_equal(rows[:, 9], base[9])  # g is not perturbed


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda c: region_of_attraction(Params(), c, grid=1), "grid must be"),
        (lambda c: monte_carlo(Params(), c, samples=0), "samples"),
        (lambda c: monte_carlo(Params(), c, spread=1.5), "spread"),
    ],
)
def test_bad_input(paper_linear_module, call, match):
    with pytest.raises(ConfigError, match=match):
        call(controller_preset("paper-poles", paper_linear_module))


def test_cli_analyze(capsys, tmp_path):
    code = main(
        [
            "analyze",
            "roa",
            "--controller",
            "paper-poles",
            "--grid",
            "11",
            "--u-max",
            "20",
            "--json",
            "--out",
            str(tmp_path),
        ]
    )
    d = json.loads(capsys.readouterr().out)
    assert code == 0 and set(d) >= {
        "controller",
        "u_max",
        "max_equal_tilt_deg",
        "success_fraction",
        "grid",
        "seconds",
    }
    assert (tmp_path / "roa-paper-poles.png").is_file()
    code = main(["analyze", "robustness", "--controller", "paper-poles", "--samples", "20", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert code == 0 and d["samples"] == 20 and 0 <= d["success_rate"] <= 1
    for args, msg in (
        (["analyze", "roa", "--grid", "1"], "grid"),
        (["analyze", "roa", "--compare", "report,nope"], "nope"),
        (["analyze", "robustness", "--spread", "-5"], "spread"),
    ):
        assert main(args) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and msg in err and err.count("\n") == 1


def test_monte_carlo_with_noise_and_delay(paper_linear_module):
    ctrl = controller_preset("paper-poles", paper_linear_module, x_ref=[0.1, 0, 0, 0, 0, 0])
    rig = RigEffects(sample_time=0.005, noise_std=(1e-4, 1e-3, 1e-3), delay=0.002)
    kw = dict(samples=40, spread=0.05, seed=3, effects=rig)
    a, b = monte_carlo(Params(), ctrl, **kw), monte_carlo(Params(), ctrl, **kw)
    np.testing.assert_array_equal(a.peak_force, b.peak_force)
    quiet = monte_carlo(Params(), ctrl, samples=40, spread=0.05, seed=3)
    assert np.median(a.peak_force) > np.median(quiet.peak_force)  # noise through differences
    assert a.to_dict()["delay"] == 0.002
    with pytest.raises(ValueError, match="delay"):
        monte_carlo(Params(), ctrl, samples=2, t_final=1.0, effects=RigEffects(delay=2.0))


@pytest.mark.parametrize("name", ["sample_time", "noise_std", "delay"])
def test_the_loose_effects_of_monte_carlo_and_analyze_are_deprecated(paper_linear_module, name):
    """Each loose keyword of the previous release still works, with a DeprecationWarning, and gives
    the run of the effects value."""
    from dipcontrol.workflows.analysis import analyze

    ctrl = controller_preset("paper-poles", paper_linear_module)
    value = {"sample_time": 0.005, "noise_std": (1e-4, 1e-3, 1e-3), "delay": 0.002}[name]
    kw = dict(samples=4, spread=0.05, seed=3, t_final=1.0)
    new = monte_carlo(Params(), ctrl, **kw, effects=RigEffects(**{name: value}))
    with pytest.warns(DeprecationWarning, match=f"monte_carlo's {name} is deprecated"):
        old = monte_carlo(Params(), ctrl, **kw, **{name: value})
    np.testing.assert_array_equal(old.peak_force, new.peak_force)
    with pytest.warns(DeprecationWarning, match=f"analyze's {name} is deprecated"):
        done = analyze(
            "robustness", Params(), [ctrl], samples=4, spread=5.0, seed=3, t_final=1.0, **{name: value}
        )
    assert done.results[0]["peak_force"] == new.to_dict()["peak_force"]


def test_monte_carlo_of_a_time_varying_law_and_its_equilibrium_force(paper_linear_module):
    """The batch gets the controller's whole law: a one-knot time-varying table gives the
    LQR's Monte Carlo, and a feed-forward force u_eq moves the cart's equilibrium
    (a constant force on the frictionless cart is never balanced: the cart runs off)."""
    lqr = controller_preset("paper-q2", paper_linear_module, x_ref=[0.1, 0, 0, 0, 0, 0])
    a = monte_carlo(Params(), lqr, samples=20, seed=3)
    b = monte_carlo(Params(), TimeVaryingFeedback.from_state_feedback(lqr), samples=20, seed=3)
    np.testing.assert_array_equal(a.success, b.success)
    np.testing.assert_array_equal(a.peak_force, b.peak_force)
    pushed = StateFeedback(K=lqr.K, x_ref=lqr.x_ref, u_eq=2.0)
    c = monte_carlo(Params(), pushed, samples=20, seed=3)
    assert a.success.all() and not c.success.any()


def test_a_controller_without_a_batch_law_gets_the_exact_bisection(paper_linear):
    """The dispatch asks the contract (``linear_law() is None``), not the controller's class."""
    from dipcontrol.control.state_feedback import LQR
    from dipcontrol.errors import ConfigError
    from dipcontrol.estimation import LQG, KalmanFilter
    from dipcontrol.model.params import Params
    from dipcontrol.workflows.analysis import analyze

    lqg = LQG(
        LQR(paper_linear, [10, 1, 100, 50, 1000, 1000], 0.01),
        KalmanFilter(paper_linear, [1e-4] * 6, [1e-6, 1e-5, 1e-5]),
    )
    res = analyze("roa", Params(), [lqg], t_final=2.0, u_max=20.0).results[0]
    assert "exact bisection" in res["method"] and res["design"]["type"] == "lqg" and res["runs"] >= 3
    assert 0 < res["max_equal_tilt_deg"] < 90
    with pytest.raises(ConfigError, match="cannot run lqg"):
        analyze("robustness", Params(), [lqg])
