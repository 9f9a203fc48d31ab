"""Closed-loop simulation: exact linear solutions, falls, limits, integrals, fixed-step methods."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from dipcontrol import DoublePendulumCart, Params
from dipcontrol.control.presets import PAPER_X0, controller_preset
from dipcontrol.control.state_feedback import DLQR, StateFeedback
from dipcontrol.errors import DipcontrolError
from dipcontrol.sim import simulate

REF = np.array([0.1, 0, 0, 0, 0, 0])


def test_linear_plant_matches_matrix_exponential(paper_linear):
    c = controller_preset("paper-q2", paper_linear, x_ref=REF)
    traj = simulate(paper_linear, c, PAPER_X0, 3.0, dt_out=0.05, rtol=1e-12, atol=1e-14)
    acl = paper_linear.A - paper_linear.B @ c.K
    z0 = PAPER_X0 - REF
    exact = np.array([scipy.linalg.expm(acl * t) @ z0 for t in traj.t]) + REF
    np.testing.assert_allclose(traj.x, exact, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(traj.u, -(exact - REF) @ c.K[0], rtol=1e-7, atol=1e-8)
    assert traj.status == "stabilized" and traj.t[-1] == pytest.approx(3.0)


def test_integrals_match_lyapunov_on_linear_plant(paper_linear):
    """effort, ITSE and quadratic cost (extra ODE states) vs closed-form Lyapunov solutions."""
    c = controller_preset("paper-q4", paper_linear, x_ref=REF)
    traj = simulate(paper_linear, c, PAPER_X0, 20.0, dt_out=0.5, rtol=1e-12, atol=1e-14)
    acl = paper_linear.A - paper_linear.B @ c.K
    z0 = PAPER_X0 - REF

    def lyap(P):
        return scipy.linalg.solve_continuous_lyapunov(acl.T, -P)

    W = np.diag([1.0, 0, 1, 0, 1, 0])
    X = lyap(W)
    itse = z0 @ lyap(X) @ z0
    effort = z0 @ lyap(c.K.T @ c.K) @ z0
    quad = z0 @ c.S @ z0  # LQR: int z'Qz + u'Ru = z0' S z0
    assert traj.integrals["itse"] == pytest.approx(itse, rel=1e-7)
    assert traj.integrals["effort"] == pytest.approx(effort, rel=1e-7)
    assert traj.integrals["quadratic"] == pytest.approx(quad, rel=1e-7)


def test_nonlinear_matches_independent_solve_ivp(paper_plant, paper_linear):
    c = controller_preset("report", paper_linear, x_ref=REF)
    traj = simulate(paper_plant, c, PAPER_X0, 5.0, dt_out=0.1)
    ref = solve_ivp(
        lambda t, x: paper_plant.dynamics(x, float(c(t, x))),
        (0, 5),
        PAPER_X0,
        method="Radau",
        rtol=1e-10,
        atol=1e-12,
        t_eval=traj.t,
    )
    np.testing.assert_allclose(traj.x, ref.y.T, atol=1e-7)


def test_fall_is_reported_at_the_right_time(paper_plant):
    """Open loop from a small tilt: compare the fall time with an independent event search."""
    zero = StateFeedback(K=np.zeros((1, 6)), name="open-loop")
    x0 = np.array([0, 0, 0.05, 0, 0.02, 0])
    traj = simulate(paper_plant, zero, x0, 10.0)
    assert traj.status == "fell" and "link" in traj.message

    def ev(t, x):
        return np.pi / 2 - max(abs(x[2]), abs(x[4]))

    ev.terminal = True
    ref = solve_ivp(lambda t, x: paper_plant.dynamics(x), (0, 10), x0, rtol=1e-11, atol=1e-12, events=ev)
    assert traj.t_event == pytest.approx(ref.t_events[0][0], abs=1e-6)
    assert traj.t[-1] == pytest.approx(traj.t_event)
    assert max(abs(traj.x[-1, 2]), abs(traj.x[-1, 4])) == pytest.approx(np.pi / 2, abs=1e-6)


def test_force_limit_and_track_limit(paper_plant, paper_linear):
    c = controller_preset("paper-q4", paper_linear, x_ref=REF)
    traj = simulate(paper_plant, c, PAPER_X0, 3.0, u_max=5.0)
    assert np.abs(traj.u).max() <= 5.0 + 1e-12
    assert traj.status == "fell"
    slow = controller_preset("report", paper_linear)
    traj = simulate(paper_plant, slow, PAPER_X0, 5.0, x_max=0.05)
    assert traj.status == "left_track" and abs(traj.x[-1, 0]) == pytest.approx(0.05, abs=1e-6)


def test_diverging_run_returns_quickly(paper_plant):
    """Positive feedback on the cart position: the state runs away and the run says so."""
    runaway = StateFeedback(K=[[-1e3, 0, 0, 0, 0, 0]], name="runaway")
    traj = simulate(paper_plant, runaway, [0.01, 0, 0, 0, 0, 0], 10.0, fall_angle=None)
    assert traj.status == "diverged" and traj.t_event < 2.0 and "passed 10000" in traj.message


def test_stiff_run_is_bounded_by_wall_time(paper_plant):
    """Absurd gains make the loop extremely stiff: the budget ends it, with the part done."""
    stiff = StateFeedback(K=np.full((1, 6), -1e9), name="stiff")
    traj = simulate(paper_plant, stiff, PAPER_X0, 10.0, fall_angle=None, max_wall_time=1.0)
    assert traj.status == "diverged" and "wall-time" in traj.message
    assert traj.t_event < 10.0 and traj.t[-1] == traj.t_event  # the part done, up to the stop


def test_wall_time_budget(paper_plant, paper_linear):
    c = controller_preset("report", paper_linear)
    traj = simulate(paper_plant, c, PAPER_X0, 50.0, max_wall_time=0.05)
    assert traj.status == "diverged" and "wall-time" in traj.message


def test_not_settled_status(paper_plant, paper_linear):
    c = controller_preset("paper-q1", paper_linear, x_ref=REF)
    assert simulate(paper_plant, c, PAPER_X0, 2.0).status == "not_settled"


def test_sampled_rk4_is_fourth_order_and_euler_first_order(paper_plant, paper_linear):
    """With the force held over 10 ms samples, RK4 sub-steps converge to the exact ZOH loop
    (DOP853 between samples) at order 4 and Euler at order 1: halving dt divides their errors
    by about 16 and 2."""
    c = DLQR(paper_linear, np.eye(6), 1.0, 0.01, x_ref=REF)
    exact = simulate(paper_plant, c, PAPER_X0, 1.0, rtol=1e-13, atol=1e-14).x[-1]

    def error(method, dt):
        return np.abs(simulate(paper_plant, c, PAPER_X0, 1.0, method=method, dt=dt).x[-1] - exact).max()

    rk4 = [error("rk4", dt) for dt in (0.01, 0.005)]
    euler = [error("euler", dt) for dt in (0.0025, 0.00125)]
    assert 12 < rk4[0] / rk4[1] < 20
    assert 1.7 < euler[0] / euler[1] < 2.3
    assert euler[1] > 100 * rk4[1]


def test_euler_drifts(paper_plant, paper_linear):
    """The course report's explicit Euler: energy of the passive plant grows, RK4 keeps it."""
    zero = StateFeedback(K=np.zeros((1, 6)))
    x0 = np.array([0, 0, 3.0, 0, 3.0, 0])  # hanging near down-down: a passive oscillation
    e0 = paper_plant.energy(x0).total
    drift = {}
    for method in ("euler", "rk4"):
        traj = simulate(paper_plant, zero, x0, 5.0, method=method, dt=1e-3, fall_angle=None)
        drift[method] = abs(paper_plant.energy(traj.x[-1]).total - e0)
    assert drift["euler"] > 1e-3 and drift["rk4"] < 1e-8


def test_sampled_controller_holds_force(paper_plant, paper_linear):
    c = DLQR(paper_linear, np.eye(6), 1.0, 0.02, x_ref=REF)
    traj = simulate(paper_plant, c, PAPER_X0, 2.0, dt_out=0.005)
    held = traj.u[:80].reshape(-1, 4)  # 4 outputs per 20 ms sample, starting at t = 0
    assert np.allclose(held, held[:, :1])
    assert traj.status in ("stabilized", "not_settled")


def test_trajectory_exports(paper_plant, paper_linear, tmp_path):
    c = controller_preset("paper-q2", paper_linear, x_ref=REF)
    traj = simulate(paper_plant, c, PAPER_X0, 1.0)
    text = traj.to_csv(str(tmp_path / "t.csv"))
    data = np.loadtxt(tmp_path / "t.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 1:7], traj.x, rtol=1e-9, atol=1e-12)
    assert text.splitlines()[0] == "t,x,xdot,theta1,theta1dot,theta2,theta2dot,u"
    import json

    d = json.loads(traj.to_json())
    assert d["status"] == traj.status and len(d["t"]) == len(traj.t)
    pd = pytest.importorskip("pandas")
    assert isinstance(traj.to_pandas(), pd.DataFrame)
    assert traj.y.shape == (len(traj.t), 3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"x0": [0, 0, np.nan, 0, 0, 0]}, "NaN"),
        ({"x0": [0, 0, 0]}, "6 entries"),
        ({"t_final": -1}, "t_final"),
        ({"u_max": 0}, "u_max"),
        ({"method": "magic"}, "unknown method"),
    ],
)
def test_bad_input(paper_plant, paper_linear, kwargs, match):
    c = controller_preset("paper-q2", paper_linear)
    args = {"x0": PAPER_X0, "t_final": 1.0, **kwargs}
    with pytest.raises(DipcontrolError, match=match):
        simulate(paper_plant, c, args.pop("x0"), args.pop("t_final"), **args)


def test_friction_plant_runs(paper_linear):
    plant = DoublePendulumCart(Params(b0=0.5, b1=0.01, b2=0.01))
    c = controller_preset("paper-q2", plant.linearize(), x_ref=REF)
    assert simulate(plant, c, PAPER_X0, 6.0).status == "stabilized"


def test_recorded_force_is_the_held_one_between_samples(paper_plant, paper_linear):
    """Ts = 3 ms, outputs every 10 ms: u(t) is the force of the last sample, K (x(t_s) - x_ref)."""
    c = DLQR(paper_linear, np.eye(6), 1.0, 0.003, x_ref=REF)
    coarse = simulate(paper_plant, c, PAPER_X0, 0.3, dt_out=0.01)
    fine = simulate(paper_plant, c, PAPER_X0, 0.3, dt_out=0.001)  # contains every sample time
    samples = np.floor(coarse.t / 0.003 + 1e-9) * 0.003
    samples[-1] = 0.297  # no sample at t_final itself: the run ends holding the last one
    x_at = np.array([fine.x[np.argmin(np.abs(fine.t - ts))] for ts in samples])
    np.testing.assert_allclose(coarse.u, -(x_at - REF) @ c.K[0], rtol=1e-7, atol=1e-9)


def test_final_time_is_always_an_output(paper_plant, paper_linear):
    c = controller_preset("paper-q2", paper_linear, x_ref=REF)
    a = simulate(paper_plant, c, PAPER_X0, 0.25, dt_out=0.1)
    b = simulate(paper_plant, c, PAPER_X0, 0.25, dt_out=0.05)
    assert a.t[-1] == b.t[-1] == 0.25 and list(a.t) == pytest.approx([0, 0.1, 0.2, 0.25])
    assert a.integrals["itse"] == pytest.approx(b.integrals["itse"], rel=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"error_weight": np.eye(6)}, "error_weight"),
        ({"error_weight": [1, 2]}, "error_weight"),
        ({"cost_weights": ([1, 2, 3], 1.0)}, "cost weight Q"),
        ({"u_max": True}, "u_max"),
        ({"method": "rk3"}, "unknown method"),
    ],
)
def test_bad_weights_and_steps(paper_plant, paper_linear, kwargs, match):
    c = controller_preset("paper-q2", paper_linear)
    with pytest.raises(DipcontrolError, match=match):
        simulate(paper_plant, c, PAPER_X0, 0.1, **kwargs)


def test_a_plain_function_is_not_a_controller(paper_plant):
    with pytest.raises(DipcontrolError, match=r"controller contract.*OpenLoop"):
        simulate(paper_plant, lambda t, x: 0.0, PAPER_X0, 0.1)


def test_sampled_period_not_a_multiple_of_dt_takes_equal_sub_steps(paper_plant, paper_linear):
    """Ts = 10 ms with dt = 3 ms: 4 sub-steps of 2.5 ms, the force held over each period."""
    c = DLQR(paper_linear, np.eye(6), 1.0, 0.01)
    traj = simulate(paper_plant, c, PAPER_X0, 0.1, method="rk4", dt=0.003, dt_out=0.0025)
    assert traj.inputs["dt"] == pytest.approx(0.0025) and traj.inputs["sample_time"] == 0.01
    held = traj.u[:-1].reshape(-1, 4)
    assert np.all(held == held[:, :1]) and len(np.unique(held[:, 0])) == held.shape[0]


def test_one_options_object_gives_the_same_run_as_the_keywords(paper_plant, paper_linear):
    from dipcontrol.sim.options import SimOptions

    ctrl = controller_preset("report", paper_linear)
    opts = SimOptions(u_max=20.0, dt_out=0.05, method="rk4", dt=2e-3)
    a = simulate(paper_plant, ctrl, PAPER_X0, 2.0, opts)
    b = simulate(paper_plant, ctrl, PAPER_X0, 2.0, u_max=20.0, dt_out=0.05, method="rk4", dt=2e-3)
    np.testing.assert_array_equal(a.x, b.x)
    c = simulate(paper_plant, ctrl, PAPER_X0, 2.0, opts, u_max=5.0)  # a keyword replaces a field
    assert np.abs(c.u).max() <= 5.0 < np.abs(a.u).max()
    with pytest.raises(DipcontrolError, match=r"unknown simulation option.*u_maxx"):
        simulate(paper_plant, ctrl, PAPER_X0, 2.0, u_maxx=1.0)
    with pytest.raises(DipcontrolError, match="options must be a SimOptions"):
        simulate(paper_plant, ctrl, PAPER_X0, 2.0, [0.1, 0, 0, 0, 0, 0])
