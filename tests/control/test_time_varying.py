"""The controller contract and the time-varying affine feedback ``u = u_ff(t) - K(t)(x - x_ref(t))``.

Expected values come from NumPy's ``np.interp`` (an independent interpolation), from SciPy's
``solve_ivp`` with the law written out in the test, and from the constant LQR it generalises.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dipcontrol import DoublePendulumCart, Params
from dipcontrol.control.contract import Controller
from dipcontrol.control.presets import PAPER_POLES, PAPER_X0
from dipcontrol.control.state_feedback import DLQR, LQR, PolePlacement, StateFeedback
from dipcontrol.control.time_varying import OpenLoop, TimeVaryingFeedback
from dipcontrol.errors import DesignError
from dipcontrol.estimation.kalman import KalmanFilter
from dipcontrol.estimation.output_feedback import LQG
from dipcontrol.sim import RigEffects, simulate

PLANT = DoublePendulumCart(Params())
LIN = PLANT.linearize()
LQR_Q = LQR(LIN, np.eye(6), 1.0, name="paper-q1")


def swing_schedule(seed: int = 0) -> TimeVaryingFeedback:
    """Gains, forces and references that vary strongly over 2 s, ending at the upright LQR."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 2.0, 41)
    scale = 1 + 0.5 * np.sin(3 * t)[:, None]
    K = LQR_Q.K[0] * scale
    u_ff = 3.0 * np.sin(5 * t) * (t < 1.8)
    x_ref = np.zeros((t.size, 6))
    x_ref[:, 0] = 0.1 * np.sin(2 * t) * (2 - t) / 2
    x_ref[:, 2] = 0.05 * np.cos(4 * t) * (2 - t) / 2
    x_ref[:, 4] = x_ref[:, 2] * rng.uniform(0.5, 1.5)
    return TimeVaryingFeedback(t, K, u_ff, x_ref, name="swing-like")


def test_every_controller_follows_the_contract():
    lqg = LQG(LQR_Q, KalmanFilter(LIN, np.full(6, 1e-4), [1e-6, 1e-5, 1e-5]))
    ctrls = [
        LQR_Q,
        DLQR(LIN, np.eye(6), 1.0, 0.01),
        PolePlacement(LIN, PAPER_POLES),
        StateFeedback(K=np.zeros((1, 6))),
        lqg,
        swing_schedule(),
        OpenLoop(),
    ]
    for c in ctrls:
        assert isinstance(c, Controller), type(c).__name__
        assert c.x_ref.shape == (6,) and isinstance(c.describe()["type"], str)
        assert np.isfinite(c(0.0, np.zeros(6)))
    assert [c.estimator is not None for c in ctrls] == [False] * 4 + [True, False, False]
    assert LQR_Q.weights[0] is LQR_Q.Q and StateFeedback(K=np.zeros((1, 6))).weights is None


def test_interpolation_equals_np_interp_and_holds_the_ends():
    tvf = swing_schedule()
    times = np.concatenate([[-1.0, 0.0, 2.0, 5.0], np.random.default_rng(1).uniform(0, 2, 50)])
    for t in times:
        K, u, ref = tvf.at(t)
        want_K = [np.interp(t, tvf.t, tvf.K[:, 0, j]) for j in range(6)]
        want_ref = [np.interp(t, tvf.t, tvf.x_plan[:, j]) for j in range(6)]
        np.testing.assert_allclose(K, want_K, rtol=1e-14, atol=1e-12)
        np.testing.assert_allclose(ref, want_ref, rtol=1e-14, atol=1e-15)
        assert u == pytest.approx(np.interp(t, tvf.t, tvf.u_ff), abs=1e-13)
    np.testing.assert_array_equal(tvf.x_ref, tvf.x_plan[-1])
    assert tvf.u_eq == tvf.u_ff[-1]


def test_constant_tables_reproduce_the_lqr_run_exactly():
    tvf = TimeVaryingFeedback.from_state_feedback(LQR_Q)
    for method in ("dop853", "rk4"):
        a = simulate(PLANT, LQR_Q, PAPER_X0, 2.0, method=method)
        b = simulate(PLANT, tvf, PAPER_X0, 2.0, method=method, cost_weights=LQR_Q.weights)
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.u, b.u)
        assert a.integrals == b.integrals and a.status == b.status


def test_dop853_follows_the_law_written_out_with_np_interp():
    """The law written out with np.interp, integrated knot by knot (the reference).

    The law is piecewise linear in t, so the right-hand side has a kink at every knot, where an
    integrator's error estimate (which assumes smoothness) fails. The reference is therefore
    integrated from knot to knot at rtol 1e-12 (its own error: 6e-11 against rtol 1e-10), and
    ``simulate`` must break its DOP853 steps at the knots too. On smooth pieces its error at
    rtol 1e-9 on states of order 0.1 over this stable loop is a few 1e-9 (1.9e-9 measured): the
    test allows 2e-8. Stepping across the knots instead errs by 8e-8 to 3e-7, machine-dependent.
    """
    tvf = swing_schedule()
    x0 = PAPER_X0 * 0.5
    grid = np.linspace(0, 3, 31)

    def law(t, x):
        K = np.array([np.interp(t, tvf.t, tvf.K[:, 0, j]) for j in range(6)])
        ref = np.array([np.interp(t, tvf.t, tvf.x_plan[:, j]) for j in range(6)])
        return np.interp(t, tvf.t, tvf.u_ff) - K @ (x - ref)

    bounds = np.union1d(tvf.t[tvf.t < 3.0], [3.0])
    ref, x = [x0], x0
    for a, b in itertools.pairwise(bounds):
        inside = grid[(grid > a) & (grid <= b)]
        piece = solve_ivp(
            lambda t, x: PLANT.dynamics(x, law(t, x)),
            (a, b),
            x,
            method="DOP853",
            rtol=1e-12,
            atol=1e-14,
            t_eval=np.union1d(inside, [b]),
        )
        x = piece.y[:, -1]
        ref += [piece.y[:, list(piece.t).index(t)] for t in inside]
    traj = simulate(PLANT, tvf, x0, 3.0, dt_out=0.1)
    np.testing.assert_allclose(traj.x, np.array(ref), atol=2e-8, rtol=0)
    assert traj.status in ("stabilized", "not_settled")


def test_sampled_loop_with_rig_effects_applies_the_law_at_each_sample():
    tvf = swing_schedule()
    Ts = 0.005
    traj = simulate(
        PLANT,
        TimeVaryingFeedback(tvf.t, tvf.K, tvf.u_ff, tvf.x_plan, Ts),
        PAPER_X0 * 0.5,
        2.5,
        dt_out=Ts,
        dt=1e-3,
        effects=RigEffects(delay=Ts),
    )
    assert traj.inputs["sample_time"] == Ts and traj.status in ("stabilized", "not_settled")
    # with a one-sample delay the force applied from sample k on is the law at sample k - 1
    k = np.arange(1, len(traj.t) - 1)
    want = [tvf(traj.t[i - 1], traj.x[i - 1]) for i in k]
    np.testing.assert_allclose(traj.u[k], want, rtol=1e-12, atol=1e-12)


def test_shifts_the_plant_allows_and_only_those():
    tvf = swing_schedule()
    moved = tvf.with_setpoint([0.3, 0, 2 * np.pi, 0, -2 * np.pi, 0])
    np.testing.assert_allclose(
        moved.x_plan - tvf.x_plan, np.tile([0.3, 0, 2 * np.pi, 0, -2 * np.pi, 0], (tvf.t.size, 1))
    )
    with pytest.raises(DesignError, match="whole turns"):
        tvf.with_setpoint([0, 0, 0.1, 0, 0, 0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"t": [0.0, 0.0]}, "strictly increasing"),
        ({"K": np.zeros((3, 6))}, "K must be"),
        ({"u_ff": [0.0, np.nan]}, "u_ff must be"),
        ({"x_ref": np.zeros((2, 5))}, "x_ref must be"),
        ({"sample_time": -1.0}, "sample_time"),
    ],
)
def test_bad_tables_are_one_line_errors(kwargs, match):
    args = {"t": [0.0, 1.0], "K": np.zeros((2, 6)), "u_ff": [0.0, 0.0], "x_ref": np.zeros(6), **kwargs}
    with pytest.raises(DesignError, match=match):
        TimeVaryingFeedback(**args)
