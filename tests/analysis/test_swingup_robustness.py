"""Swing-up robustness: the batch Monte Carlo against the fixed-step loop, the EKF, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from dipcontrol import DoublePendulumCart, Params
from dipcontrol.analysis.robustness import sample_params
from dipcontrol.sim import RigEffects, simulate

U_MAX, X_MAX = 20.0, 0.5


@pytest.fixture(scope="module")
def plan():
    from dipcontrol.planning.plan import plan_swingup

    return plan_swingup(Params.preset("habib-ayankoso"), T=2.0, N=40, starts=2, u_max=U_MAX, x_max=X_MAX)


@pytest.mark.slow
def test_batch_swingup_rows_equal_the_rk4_loop_and_the_excursion_bisection(plan):
    """Rows of the batch kernel (TVLQR as shared feedback, no fall angle) equal ``simulate(method="rk4")``."""
    from dipcontrol.analysis.swingup_robustness import EXCURSION_TOL, monte_carlo_swingup, worst_excursion
    from dipcontrol.sim.batch import STATUS_NAMES

    ctrl = plan.controller()
    t_final = plan.T + 1.0
    mc = monte_carlo_swingup(plan, ctrl, samples=3, spread=0.05, seed=4, t_final=t_final)
    rows = sample_params(plan.params, 3, 0.05, 4)
    assert np.array_equal(mc.params, rows)
    peaks = []
    for i, row in enumerate(rows):
        p = Params(*row)
        run = simulate(
            DoublePendulumCart(p),
            ctrl,
            plan.x0,
            t_final,
            method="rk4",
            dt=1e-3,
            dt_out=1e-3,
            u_max=U_MAX,
            x_max=X_MAX,
            fall_angle=None,
        )
        assert mc.status[i] == "completed" and run.status != "left_track"
        assert abs(np.abs(run.u).max() - mc.peak_force[i]) < 1e-6
        peaks.append(np.abs(run.x[:, 0]).max())
    assert STATUS_NAMES[0] == "completed"
    # the bisection on the kernel's band test brackets the largest |x| of the loop's step ends
    assert 0 <= mc.worst_abs_x - max(peaks) <= EXCURSION_TOL + 1e-9
    assert worst_excursion(lambda band: None, X_MAX, _Left()) == X_MAX


class _Left:
    """A batch result with a row that left the track (status code 2)."""

    status = np.array([0, 2])


@pytest.mark.slow
def test_monte_carlo_swingup_final_states_equal_the_loop(plan):
    from dipcontrol.sim.batch import AffineLaw, BatchLimits, simulate_batch

    ctrl = plan.controller()
    rows = sample_params(plan.params, 2, 0.05, 1)
    res = simulate_batch(
        rows,
        AffineLaw(feedback=ctrl),
        plan.x0,
        1.2,
        dt=1e-3,
        limits=BatchLimits(u_max=U_MAX, x_max=X_MAX, fall_angle=np.inf),
    )
    for i, row in enumerate(rows):
        run = simulate(
            DoublePendulumCart(Params(*row)),
            ctrl,
            plan.x0,
            1.2,
            method="rk4",
            dt=1e-3,
            u_max=U_MAX,
            x_max=X_MAX,
            fall_angle=None,
        )
        assert np.allclose(res.x_final[i], run.x[-1], rtol=0, atol=1e-9)


def test_transition_matrix_equals_expm(rng):
    from dipcontrol.estimation.ekf import transition_matrix

    A = DoublePendulumCart(Params()).linearize([0.1, 0.5, 2.0, -3.0, 2.5, 4.0], 5.0).A
    assert np.allclose(transition_matrix(A, 0.005), scipy.linalg.expm(A * 0.005), rtol=0, atol=1e-10)


def test_ekf_prediction_is_the_nonlinear_flow_and_start_resets_the_covariance():
    """predict() integrates the nonlinear model (checked against SciPy's DOP853); start() copies."""
    from dipcontrol.estimation.ekf import ExtendedKalmanFilter

    params = Params()
    plant = DoublePendulumCart(params)
    ekf = ExtendedKalmanFilter(params, [1e-8, 1e-6, 1e-6], 0.005)
    x = np.array([0.1, -0.5, 2.8, 4.0, 3.3, -6.0])
    want = scipy.integrate.solve_ivp(
        lambda t, z: plant.dynamics(z, 7.0), (0, 0.005), x, method="DOP853", rtol=1e-12, atol=1e-12
    ).y[:, -1]
    run = ekf.start()
    assert np.allclose(run.predict(x, 7.0), want, rtol=0, atol=1e-9)
    assert not np.array_equal(run.P, ekf.P0) and np.array_equal(ekf.P, ekf.P0)
    y = want[[0, 2, 4]]
    filt = run.update(want + 0.01, y)
    assert np.abs(filt[[0, 2, 4]] - y).max() < 0.01  # the measurement pulls the positions towards y
    assert np.array_equal(ekf.start().P, ekf.P0)


@pytest.mark.slow
def test_noise_case_with_the_ekf_swings_up_deterministically(plan):
    """Sensor noise (0.1 mm, 1 mrad) at 200 Hz with output feedback on the EKF's estimate."""
    from dipcontrol.estimation.ekf import ExtendedKalmanFilter
    from dipcontrol.estimation.output_feedback import OutputFeedback

    std = np.array([1e-4, 1e-3, 1e-3])
    ofb = OutputFeedback(plan.controller(), ExtendedKalmanFilter(plan.params, std**2, 0.005))
    assert ofb.estimator is not None and ofb.sample_time == 0.005
    effects = RigEffects(sample_time=0.005, noise_std=tuple(std), seed=0)
    runs = [plan.simulate(controller=ofb, effects=effects) for _ in range(2)]
    assert np.array_equal(runs[0].x, runs[1].x)  # the loop ran a fresh filter each time
    run = runs[0]
    assert run.status == "stabilized", run.message
    assert np.abs(run.u).max() <= U_MAX + 1e-9 and np.abs(run.x[:, 0]).max() <= X_MAX
    err = np.abs(run.x_est - run.x)
    assert err[:, [0, 2, 4]].max() < 5 * std.max() * 3  # positions within a few sigma


def test_cli_monte_carlo_flags_are_checked_before_anything_runs(tmp_path, capsys):
    from dipcontrol import cli

    out = tmp_path / "never"
    code = cli.main(["swingup", "--monte-carlo", "0", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: --monte-carlo takes") and err.count("\n") == 1
    assert not out.exists()


@pytest.mark.slow
def test_cli_swingup_monte_carlo_writes_table_json_and_plot(tmp_path, capsys):
    from dipcontrol import cli

    out = tmp_path / "mc"
    code = cli.main(
        [
            "swingup",
            "--preset",
            "uniform-rods",
            "--T",
            "1.8",
            "--N",
            "40",
            "--starts",
            "1",
            "--monte-carlo",
            "20",
            "--t-final",
            "2.4",
            "--json",
            "--no-animation",
            "--out",
            str(out),
        ]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    r = json.loads(captured.out)["robustness"]
    assert len(r["cases"]) == 10 and r["monte_carlo"]["samples"] == 20
    assert {"success_rate", "worst_abs_x", "worst_abs_u"} <= set(r["monte_carlo"])
    assert r["worst_abs_u"] <= U_MAX + 1e-9 and r["worst_abs_x"] <= X_MAX + 1e-9
    noise = [c for c in r["cases"] if c["case"].startswith("sensor noise")]
    assert noise[0]["estimator"] == "extended Kalman filter"
    assert json.loads((out / "robustness.json").read_text()) == r
    assert (out / "robustness.png").stat().st_size > 0


def test_the_ten_cases_of_the_cartpole_perturb_its_one_link():
    """N links: each case scales the single link's fields as the double's (hand numbers)."""
    from dipcontrol.analysis.swingup_robustness import robustness_case_list

    cases = {name: (p, dx0, fx) for name, p, dx0, fx in robustness_case_list(Params.preset("cartpole"))}
    assert len(cases) == 10
    heavy, light = cases["masses +20%"][0], cases["masses -20%"][0]
    assert np.allclose([heavy.M, heavy.m1, light.M, light.m1], [1.2, 0.12, 0.8, 0.08], rtol=1e-12)
    long = cases["lengths +10%"][0]
    assert np.allclose([long.L1, long.l1, long.M, long.m1], [1.1, 0.55, 1.0, 0.1], rtol=1e-12)
    assert np.isclose(cases["J x2"][0].J1, 2 * 0.1 * 1.0**2 / 12, rtol=1e-12)
    assert np.array_equal(cases["initial angles +0.05 rad"][1], [0, 0, 0.05, 0])
    assert cases["sensor noise 0.1 mm, 1 mrad"][2].noise_std == (1e-4, 1e-3)


@pytest.fixture(scope="module")
def cartpole_plan():
    from dipcontrol.planning.plan import plan_swingup

    return plan_swingup(Params.preset("cartpole"), T=2.0, N=40, starts=1, u_max=U_MAX, x_max=X_MAX)


@pytest.mark.slow
def test_cartpole_monte_carlo_rows_equal_the_rk4_loop(cartpole_plan):
    """The batch Monte Carlo of a one-link plan: its peak forces and verdicts are the RK4 loop's."""
    from dipcontrol.analysis.swingup_robustness import monte_carlo_swingup
    from dipcontrol.model.plant import plant_for
    from dipcontrol.sim.outcome import recovered

    plan = cartpole_plan
    ctrl = plan.controller()
    t_final = plan.T + 2.0
    mc = monte_carlo_swingup(plan, ctrl, samples=3, spread=0.05, seed=2, t_final=t_final)
    assert mc.params.shape == (3, 8)
    for i, row in enumerate(mc.params):
        run = simulate(
            plant_for(Params.from_tuple(row)),
            ctrl,
            plan.x0,
            t_final,
            method="rk4",
            dt=1e-3,
            dt_out=1e-3,
            u_max=U_MAX,
            x_max=X_MAX,
            fall_angle=None,
        )
        assert abs(np.abs(run.u).max() - mc.peak_force[i]) < 1e-6
        ok = recovered(run.x[-1:], np.array([run.status != "left_track"]), plan.x_goal)[0]
        assert bool(mc.success[i]) == bool(ok)
    assert mc.success.any()


@pytest.mark.slow
def test_cli_swingup_monte_carlo_of_the_cartpole(tmp_path, capsys):
    """``--monte-carlo`` for N != 2 links: the ten cases and the plants, written beside the run."""
    from dipcontrol import cli

    out = tmp_path / "mc1"
    args = ["swingup", "--preset", "cartpole", "--T", "2.0", "--N", "40", "--starts", "1"]
    args += ["--monte-carlo", "6", "--t-final", "4.0", "--json", "--no-animation", "--out", str(out)]
    code = cli.main(args)
    captured = capsys.readouterr()
    assert code == 0, captured.err
    r = json.loads(captured.out)["robustness"]
    assert len(r["cases"]) == 10 and r["monte_carlo"]["samples"] == 6
    nominal = {c["case"]: c for c in r["cases"]}
    assert nominal["5 ms sampling"]["success"] and nominal["initial angles +0.05 rad"]["success"]
    assert r["worst_abs_u"] <= U_MAX + 1e-9 and r["worst_abs_x"] <= X_MAX + 1e-9
    assert nominal["sensor noise 0.1 mm, 1 mrad"]["estimator"] == "extended Kalman filter"
    assert json.loads((out / "robustness.json").read_text()) == r
