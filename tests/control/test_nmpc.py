"""The nonlinear MPC: LQR equivalence, hard limits, recovery beyond LQR, determinism, rig, failure."""

from __future__ import annotations

import numpy as np
import pytest

from dipcontrol.control import nmpc, nmpc_solvers
from dipcontrol.control.contract import Controller
from dipcontrol.control.nmpc_config import NMPCConfig
from dipcontrol.control.presets import CONTROLLER_PRESETS, controller_preset
from dipcontrol.control.state_feedback import DLQR
from dipcontrol.model.params import Params
from dipcontrol.model.plant import DoublePendulumCart
from dipcontrol.sim import RigEffects, simulate
from dipcontrol.sim.outcome import recovered

U_MAX, X_MAX = 20.0, 0.5
PLANT = DoublePendulumCart(Params())


def tilt(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    return np.array([0.0, 0.0, a, 0.0, a, 0.0])


def test_contract():
    ctrl = nmpc.NMPC(horizon=10)
    assert isinstance(ctrl, Controller)
    assert ctrl.sample_time == 0.02 and ctrl.estimator is None and ctrl.u_eq == 0.0
    assert ctrl.describe()["type"] == "nmpc"
    moved = ctrl.with_setpoint([0.1, 0, 0, 0, 0, 0])
    assert moved.x_ref[0] == 0.1 and ctrl.x_ref[0] == 0.0


def test_one_frozen_configuration_serves_keywords_from_config_and_with_setpoint():
    import dataclasses

    ctrl = nmpc.NMPC(horizon=10, sample_time=0.025, Q=[1, 2, 3, 4, 5, 6], u_max=15.0, name="m")
    c = ctrl.config
    assert isinstance(c, NMPCConfig) and (c.horizon, c.sample_time, c.u_max, c.name) == (10, 0.025, 15.0, "m")
    np.testing.assert_array_equal(c.Q, np.diag([1.0, 2, 3, 4, 5, 6]))
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.horizon = 20
    same = nmpc.NMPC.from_config(ctrl.params, c)
    assert same.describe() == ctrl.describe()
    moved = ctrl.with_setpoint([0.1, 0, 0, 0, 0, 0])
    assert dataclasses.replace(moved.config, x_ref=None).to_dict() == c.to_dict()
    assert moved.config.x_ref.tolist() == [0.1, 0, 0, 0, 0, 0] and c.x_ref is None
    from dipcontrol.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown NMPC option"):
        nmpc.NMPC(horizons=10)
    with pytest.raises(ConfigError, match="not both"):
        nmpc.NMPC(config=c, horizon=5)


def test_warm_up_is_recorded_apart_and_the_compile_happens_before_the_first_step(monkeypatch):
    """Construction compiles and warms up; the loop then builds no CasADi function, and its step
    statistics count only its own samples, the warm-up reported beside them."""
    ctrl = nmpc.NMPC(horizon=12, substeps=3)  # a prediction model no other test compiles
    assert ctrl.stats.t == []  # warmed up, and no step recorded yet

    def built_in_the_loop(*args, **kwargs):
        raise AssertionError("a CasADi function was built inside the loop")

    monkeypatch.setattr(nmpc, "horizon_functions", built_in_the_loop)
    monkeypatch.setattr(nmpc_solvers, "stage_functions", built_in_the_loop)
    traj = simulate(PLANT, ctrl, tilt(3.0), 0.2, u_max=U_MAX, x_max=X_MAX)
    st = ctrl.statistics()
    assert st.fallbacks == 0 and ctrl.stats.t[0] == 0.0
    assert st.steps == len(ctrl.stats.seconds) == round(0.2 / 0.02)  # the two warm-up solves are not steps
    assert st.warm_up_ms == ctrl.warm_up_seconds * 1e3
    assert traj.inputs["controller"]["solve_stats"]["warm_up_ms"] == st.warm_up_ms


@pytest.mark.parametrize("solver", ["qrqp", "daqp"])
def test_mean_qp_iterations_is_the_mean_of_the_reported_counts(solver):
    """qrqp reports its iterations; daqp (through CasADi) reports -1, which is no count, not a
    negative one: the mean is then NaN (null in metrics.json)."""
    ctrl = nmpc.NMPC(horizon=15, solver=solver)
    simulate(PLANT, ctrl, tilt(3.0), 0.4, u_max=U_MAX, x_max=X_MAX)
    reported = [n for n in ctrl.stats.qp_iterations if n is not None]
    st = ctrl.statistics()
    assert all(n >= 0 for n in reported)
    if solver == "qrqp":
        assert len(reported) == st.steps and st.mean_qp_iterations >= 0
        assert st.mean_qp_iterations == pytest.approx(np.mean(reported), rel=1e-12)
    else:
        assert reported == [] and np.isnan(st.mean_qp_iterations)


@pytest.mark.parametrize("solver", ["qpoases", "daqp", "qrqp"])
def test_first_move_equals_dlqr_without_active_constraints(solver):
    """Unconstrained, converged, near upright: u_0 = -K x0 of the DLQR of the same Q, R, Ts
    (the terminal cost is that DLQR's DARE solution), to 1e-4 relative."""
    Q, R, Ts = [20, 1, 50, 1, 50, 1], 0.05, 0.02
    ctrl = nmpc.NMPC(
        horizon=40,
        sample_time=Ts,
        Q=Q,
        R=R,
        u_max=None,
        x_max=None,
        solver=solver,
        max_iter_cold=30,
        tol=1e-12,
    )
    lqr = DLQR(PLANT.linearize(), Q, R, Ts)
    x0 = np.array([0.01, -0.02, 0.002, 0.01, -0.001, 0.005])
    u, expected = ctrl(0.0, x0), -lqr.K[0] @ x0
    assert abs(u - expected) <= 1e-4 * abs(expected)
    assert ctrl.stats.status[0] and not ctrl.stats.fallback[0]


@pytest.fixture(scope="module")
def recovery_run():
    """12 deg equal tilt from rest, |u| <= 20 N, |x| <= 0.5 m, horizon 1 s, real-time iteration."""
    ctrl = nmpc.NMPC(horizon=50, u_max=U_MAX, x_max=X_MAX)
    traj = simulate(PLANT, ctrl, tilt(12.0), 6.0, u_max=U_MAX, x_max=X_MAX, max_wall_time=120)
    return ctrl, traj


@pytest.mark.slow
def test_recovers_a_tilt_no_lqr_preset_recovers_inside_the_limits(recovery_run):
    ctrl, traj = recovery_run
    ok = recovered(traj.x[-1:], np.array([traj.status in ("stabilized", "not_settled")]), ctrl.x_ref)
    assert traj.status == "stabilized" and ok[0]
    # the hard limits, measured on the closed-loop trajectory of the nonlinear plant
    assert np.abs(traj.u).max() <= U_MAX + 1e-12
    assert np.abs(traj.x[:, 0]).max() <= X_MAX
    assert np.abs(traj.u).max() > 0.99 * U_MAX  # the force limit was active
    for name in CONTROLLER_PRESETS:  # every LQR preset, saturated, from the same start
        lqr = simulate(
            PLANT, controller_preset(name, PLANT.linearize()), tilt(12.0), 6.0, u_max=U_MAX, x_max=X_MAX
        )
        assert lqr.status in ("left_track", "fell"), name


@pytest.mark.slow
def test_statistics_recorded(recovery_run):
    ctrl, traj = recovery_run
    st = ctrl.statistics()
    assert st.steps == round(6.0 / 0.02)
    assert np.isfinite([st.median_ms, st.p95_ms, st.max_ms]).all() and st.median_ms <= st.p95_ms <= st.max_ms
    assert st.fallbacks == 0 and st.max_sqp_iterations <= ctrl.max_iter_cold
    assert set(ctrl.stats.sqp_iterations[1:]) == {1}  # real-time iteration after the cold start
    recorded = traj.inputs["controller"]["solve_stats"]
    assert recorded["steps"] == st.steps and recorded["median_ms"] == st.median_ms
    assert len(traj.inputs["controller"]["solve_times"]["seconds"]) == st.steps


def test_constraints_hold_where_saturated_lqr_leaves_the_track():
    """8 deg: every LQR preset leaves the 0.5 m track; the NMPC stays inside both limits."""
    start = tilt(8.0)
    lqr = simulate(
        PLANT, controller_preset("report", PLANT.linearize()), start, 3.0, u_max=U_MAX, x_max=X_MAX
    )
    assert lqr.status == "left_track"
    ctrl = nmpc.NMPC(horizon=40, u_max=U_MAX, x_max=X_MAX)
    traj = simulate(PLANT, ctrl, start, 3.0, u_max=U_MAX, x_max=X_MAX, max_wall_time=60)
    assert traj.status in ("stabilized", "not_settled")
    assert np.abs(traj.u).max() <= U_MAX + 1e-12 and np.abs(traj.x[:, 0]).max() <= X_MAX
    assert np.abs(traj.x[-1, [2, 4]]).max() < np.deg2rad(0.5)


@pytest.mark.parametrize("solver", ["daqp", "qpoases"])
def test_deterministic_repeated_runs_reset_the_warm_start(solver):
    ctrl = nmpc.NMPC(horizon=25, solver=solver)
    a = simulate(PLANT, ctrl, tilt(5.0), 1.0, u_max=U_MAX, x_max=X_MAX)
    first = list(ctrl.stats.status)
    b = simulate(PLANT, ctrl, tilt(5.0), 1.0, u_max=U_MAX, x_max=X_MAX)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.u, b.u)
    assert ctrl.stats.status == first and len(first) == 50  # one record per sample, not 100


@pytest.mark.slow
def test_rig_sampling_delay_noise():
    """The sampled rig loop: 5 ms delay, encoder noise with finite-difference velocities."""
    rig = RigEffects(sample_time=0.02, delay=0.005, noise_std=(1e-4, 5e-4, 5e-4), seed=3)
    ctrl = nmpc.NMPC(horizon=25)
    runs = [simulate(PLANT, ctrl, tilt(5.0), 3.0, u_max=U_MAX, x_max=X_MAX, effects=rig) for _ in range(2)]
    np.testing.assert_array_equal(runs[0].x, runs[1].x)  # seeded: identical
    traj = runs[0]
    assert traj.status in ("stabilized", "not_settled")
    assert np.abs(traj.u).max() <= U_MAX + 1e-12 and np.abs(traj.x[:, 0]).max() <= X_MAX
    assert np.abs(traj.x[-1, [2, 4]]).max() < np.deg2rad(1.0)


def test_rig_sample_time_must_match():
    from dipcontrol.errors import ConfigError

    with pytest.raises(ConfigError, match="same sample time"):
        simulate(PLANT, nmpc.NMPC(horizon=10), tilt(1.0), 0.1, effects=RigEffects(sample_time=0.01))


def test_solver_failure_falls_back_and_says_so(monkeypatch):
    ctrl = nmpc.NMPC(horizon=15)
    x = tilt(3.0)
    assert np.isfinite(ctrl(0.0, x))
    planned = ctrl.predicted[1].copy()

    def broken(*args, **kwargs):
        raise RuntimeError("the QP could not be built")

    monkeypatch.setattr(nmpc, "condense", broken)
    u1 = ctrl(0.02, x)  # the shifted previous solution
    assert u1 == planned[1] and ctrl.stats.fallback[-1] == "shifted"
    assert ctrl.stats.status[-1].startswith("error")
    cold = nmpc.NMPC(horizon=15)
    u = cold(0.0, x)  # no solution to shift: the LQR, clipped
    assert cold.stats.fallback == ["lqr"] and cold.statistics().fallbacks == 1
    assert u == pytest.approx(float(np.clip(-cold.lqr.K[0] @ x, -U_MAX, U_MAX)))


def test_bad_options_are_one_line_errors():
    from dipcontrol.errors import ConfigError

    for kwargs in (
        {"solver": "acados"},
        {"horizon": 0},
        {"sample_time": -1.0},
        {"x_max": 0.1, "x_margin": 0.2},
        {"horizon": 10_000},
    ):
        with pytest.raises(ConfigError):
            nmpc.NMPC(**kwargs)
    with pytest.raises(ConfigError, match="not vectorised"):
        nmpc.NMPC(horizon=5)(0.0, np.zeros((3, 6)))


@pytest.mark.slow
def test_swingup_cli_tracks_the_plan_with_nmpc_inside_the_limits(tmp_path, capsys):
    """``dipcontrol swingup --tracker nmpc``: a 2.5 s plan from down-down tracked at 50 Hz
    (horizon 0.5 s, real-time iteration) and caught, inside |u| <= 20 N and |x| <= 0.5 m."""
    import json

    from dipcontrol import cli

    out = tmp_path / "swingup"
    code = cli.main(
        [
            "swingup",
            "--tracker",
            "nmpc",
            "--T",
            "2.5",
            "--starts",
            "1",
            "--no-animation",
            "--out",
            str(out),
            "--json",
        ]
    )
    summary = json.loads(capsys.readouterr().out)
    assert code == 0 and summary["status"] == "stabilized" and summary["tracker"]["type"] == "nmpc"
    assert summary["max_abs_u"] <= U_MAX + 1e-12 and summary["max_abs_x"] <= X_MAX
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["solve_time"]["fallbacks"] == 0 and metrics["solve_time"]["steps"] == round(5.5 / 0.02)
    assert (out / "solve_time.png").is_file() and 'tracker = "nmpc"' in (out / "scenario.toml").read_text()


def test_run_cli_writes_solve_time_statistics_and_plot(tmp_path, capsys):
    """``dipcontrol run --controller nmpc``: metrics.json, report and plot carry the solve times;
    the written scenario.toml rebuilds the same NMPC (type = "nmpc" with its keys)."""
    import json

    from dipcontrol import cli
    from dipcontrol.io.controller_spec import build_controller
    from dipcontrol.io.scenario import Scenario

    out = tmp_path / "run"
    code = cli.main(
        [
            "run",
            "--controller",
            "nmpc",
            "--u-max",
            "20",
            "--x-max",
            "0.5",
            "--t-final",
            "1",
            "--no-animation",
            "--out",
            str(out),
        ]
    )
    assert code == 0 and "solve time median" in capsys.readouterr().out
    metrics = json.loads((out / "metrics.json").read_text())
    st = metrics["solve_time"]
    assert st["steps"] == 50 and st["sample_time_ms"] == 20.0
    assert st["median_ms"] <= st["p95_ms"] <= st["max_ms"]
    assert st["mean_qp_iterations"] is None and st["warm_up_ms"] > 0  # daqp counts no QP iterations
    assert (out / "solve_time.png").is_file()
    assert "Solve time per step" in (out / "report.html").read_text()
    scenario = Scenario.from_toml(out / "scenario.toml")
    rebuilt = build_controller(scenario.controller, PLANT.linearize(), x_ref=scenario.x_ref)
    assert isinstance(rebuilt, nmpc.NMPC)
    assert (rebuilt.u_max, rebuilt.x_max, rebuilt.horizon) == (20.0, 0.5, 25)
    code = cli.main(
        [
            "run",
            "--config",
            str(out / "scenario.toml"),
            "--no-plots",
            "--no-animation",
            "--no-report",
            "--json",
            "--out",
            str(tmp_path / "again"),
        ]
    )
    again = json.loads(capsys.readouterr().out)
    assert code == 0 and again["max_abs_u"] == metrics["max_abs_u"]  # deterministic rerun


def test_scenario_nmpc_table_errors(tmp_path):
    from dipcontrol.errors import ConfigError
    from dipcontrol.io.controller_spec import build_controller

    with pytest.raises(ConfigError, match="unknown controller key"):
        build_controller({"type": "nmpc", "horizons": 3}, PLANT.linearize())
    with pytest.raises(ConfigError, match="solver"):
        build_controller({"type": "nmpc", "solver": "acados"}, PLANT.linearize())


@pytest.mark.slow
def test_equal_tilt_by_bisection_agrees_with_the_bracketed_search():
    """The exact-only bisection (used for the NMPC) finds what max_equal_tilt finds for an LQR."""
    from dipcontrol.analysis.equal_tilt import equal_tilt_by_bisection, max_equal_tilt

    lqr = controller_preset("report", PLANT.linearize())
    tilts = np.deg2rad([0.0, 2.0, 4.0, 6.0, 8.0])
    ok = np.array([True, True, True, False, False])  # a cheap guess; both check it exactly
    expected = max_equal_tilt(Params(), lqr, tilts, ok, 10.0, U_MAX, X_MAX, tol_deg=0.05)
    got, runs = equal_tilt_by_bisection(
        Params(), lqr, 10.0, U_MAX, X_MAX, bracket_deg=(4.0, 6.0), tol_deg=0.05
    )
    assert abs(got - expected) <= 0.05 and 4.5 <= expected <= 6.0 and runs >= 3  # issue: 5.1


@pytest.mark.slow
def test_analyze_roa_nmpc_bisects_with_the_exact_simulator(capsys, tmp_path):
    import json

    from dipcontrol import cli

    code = cli.main(
        [
            "analyze",
            "roa",
            "--controller",
            "nmpc",
            "--u-max",
            "20",
            "--x-max",
            "0.5",
            "--t-final",
            "3",
            "--json",
            "--out",
            str(tmp_path / "roa"),
        ]
    )
    result = json.loads(capsys.readouterr().out)
    assert code == 0 and result["runs"] >= 3 and "exact bisection" in result["method"]
    assert result["design"]["type"] == "nmpc"
    assert result["max_equal_tilt_deg"] > 6.0  # beyond every LQR preset (5-6 deg)
    assert (tmp_path / "roa" / "roa-nmpc.json").is_file()
    assert cli.main(["analyze", "robustness", "--controller", "nmpc"]) == 2


def test_compiled_linearisation_equals_the_virtual_machine():
    x = tilt(7.0)
    compiled, interpreted = nmpc.NMPC(horizon=20), nmpc.NMPC(horizon=20, jit=False)
    assert compiled.describe()["compiled"] and not interpreted.describe()["compiled"]
    for t in (0.0, 0.02, 0.04):
        assert compiled(t, x) == pytest.approx(interpreted(t, x), rel=1e-10, abs=1e-10)
