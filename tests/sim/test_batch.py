"""The Numba batch simulator against SciPy's DOP853, a plain NumPy RK4, exact events and the
single-run rig loop of :mod:`dipcontrol.rig` (sampling, noise, quantisation, delay, lag)."""

from __future__ import annotations

import ast
from pathlib import Path

import numba
import numpy as np
import pytest
import scipy.linalg
from _helpers import batch_keywords
from scipy.integrate import solve_ivp

from dipcontrol import DoublePendulumCart, Params
from dipcontrol.control.state_feedback import StateFeedback
from dipcontrol.control.time_varying import TimeVaryingFeedback
from dipcontrol.errors import ConfigError, ParameterError
from dipcontrol.sim import RigEffects, simulate
from dipcontrol.sim import batch as batch_module
from dipcontrol.sim.batch import (
    COMPLETED,
    DIVERGED,
    FELL,
    LEFT_TRACK,
    STATUS_NAMES,
    AffineLaw,
    BatchCosts,
    BatchEffects,
    BatchLimits,
    block_kernel,
    ideal_kernel,
    simulate_batch,
)
from dipcontrol.sim.batch.jit import COMPILED_MODULES, cache_key, compiled_sources, physics_key

W_DEFAULT = np.array([1.0, 0, 1, 0, 1, 0])
X0 = np.array([0.1, 0.0, 0.12, 0.0, -0.08, 0.1])


@pytest.fixture(scope="module")
def plant() -> DoublePendulumCart:
    return DoublePendulumCart(Params())


@pytest.fixture(scope="module")
def K_lqr(plant) -> np.ndarray:
    """LQR gain (6,) for Q = I, R = 1 on the upright linearisation (SciPy's CARE)."""
    lin = plant.linearize()
    S = scipy.linalg.solve_continuous_are(lin.A, lin.B, np.eye(6), np.eye(1))
    return (lin.B.T @ S)[0]


def numpy_rk4(plant, K, x0, steps, x_ref=None, u_max=np.inf):
    """Plain NumPy RK4 of ``plant.dynamics`` with u held over each step; states at step ends."""
    x_ref = np.zeros(6) if x_ref is None else x_ref
    x = np.array(x0, dtype=float)
    states, forces = [x], []
    for h in steps:
        u = float(np.clip(-K @ (x - x_ref), -u_max, u_max))
        k1 = plant.dynamics(x, u)
        k2 = plant.dynamics(x + h / 2 * k1, u)
        k3 = plant.dynamics(x + h / 2 * k2, u)
        k4 = plant.dynamics(x + h * k3, u)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        states.append(x)
        forces.append(u)
    return np.array(states), np.array(forces)


def dop853(fun, y0, t_final, **kw):
    return solve_ivp(fun, (0.0, t_final), y0, method="DOP853", rtol=1e-11, atol=1e-12, **kw)


def zoh_reference(plant, K, x0, t_final, dt, q_diag, r):
    """Exact ZOH closed loop: DOP853 over each step with u constant, the integrals as states."""
    y = np.concatenate([x0, np.zeros(3)])  # + effort, itse, quadratic
    for k in range(round(t_final / dt)):
        u = float(-K @ y[:6])

        def rhs(t, y, u=u):
            e = y[:6]
            return np.concatenate(
                [plant.dynamics(y[:6], u), [u * u, t * e @ (W_DEFAULT * e), e @ (q_diag * e) + r * u * u]]
            )

        y = solve_ivp(rhs, (k * dt, (k + 1) * dt), y, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    return y


# ------------------------------------------------------------------ accuracy
def test_open_loop_matches_numpy_rk4_and_is_fourth_order(plant):
    x0 = np.array([0.0, 0.2, 0.1, -0.3, 0.05, 0.2])
    exact = dop853(lambda t, x: plant.dynamics(x), x0, 0.5).y[:, -1]
    errors = []
    for dt in (0.02, 0.01):
        res = simulate_batch(
            Params(), AffineLaw(K=np.zeros(6)), x0, 0.5, dt=dt, limits=BatchLimits(fall_angle=np.inf)
        )
        ref, _ = numpy_rk4(plant, np.zeros(6), x0, [dt] * round(0.5 / dt))
        np.testing.assert_allclose(res.x_final[0], ref[-1], rtol=0, atol=1e-12)
        errors.append(np.abs(res.x_final[0] - exact).max())
    assert 12 < errors[0] / errors[1] < 20  # 2^4 = 16: RK4 order 4


def test_closed_loop_matches_numpy_rk4_and_zoh_is_first_order(plant, K_lqr):
    exact = dop853(lambda t, x: plant.dynamics(x, -K_lqr @ x), X0, 2.0).y[:, -1]
    errors = []
    for dt in (4e-3, 2e-3, 1e-3):
        res = simulate_batch(Params(), AffineLaw(K=K_lqr), X0, 2.0, dt=dt)
        assert res.status[0] == COMPLETED and res.t_end[0] == 2.0
        errors.append(np.abs(res.x_final[0] - exact).max())
    ref, forces = numpy_rk4(plant, K_lqr, X0, [1e-3] * 2000)
    np.testing.assert_allclose(res.x_final[0], ref[-1], rtol=0, atol=1e-12)
    assert res.max_abs_u[0] == pytest.approx(np.abs(forces).max(), rel=1e-12)
    # Halving dt halves the error against the continuous-time law: the ZOH is first order.
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 1.8) & (ratios < 2.2)), ratios


def test_state_and_integrals_match_exact_zoh_to_fourth_order(plant, K_lqr):
    q_diag, r = np.array([1.0, 0.5, 2.0, 0.1, 3.0, 0.2]), 0.7
    errors = []
    for dt in (0.01, 0.005):
        ref = zoh_reference(plant, K_lqr, X0, 0.4, dt, q_diag, r)
        res = simulate_batch(
            Params(), AffineLaw(K=K_lqr), X0, 0.4, dt=dt, costs=BatchCosts(q_diag=q_diag, r=r)
        )
        got = np.concatenate([res.x_final[0], [res.effort[0], res.itse[0], res.quadratic[0]]])
        np.testing.assert_allclose(got, ref, rtol=1e-5)
        errors.append(np.max(np.abs(got - ref) / np.abs(ref)))
    assert 12 < errors[0] / errors[1] < 20  # 2^4 = 16: state and integrals are 4th order


def test_last_step_is_shortened_to_end_at_t_final(plant, K_lqr):
    res = simulate_batch(Params(), AffineLaw(K=K_lqr), X0, 0.1005, dt=1e-3)
    ref, _ = numpy_rk4(plant, K_lqr, X0, [1e-3] * 100 + [0.1005 - 0.1])
    assert res.t_end[0] == 0.1005
    np.testing.assert_allclose(res.x_final[0], ref[-1], rtol=0, atol=1e-13)


def test_last_outside_is_the_interpolated_band_entry(plant, K_lqr):
    dt, t_final = 1e-3, 3.0
    band = np.array([1e-9, np.inf, 0.01, 0.05, 10.0, np.inf])
    res = simulate_batch(Params(), AffineLaw(K=K_lqr), X0, t_final, dt=dt, costs=BatchCosts(band=band))
    states, _ = numpy_rk4(plant, K_lqr, X0, [dt] * round(t_final / dt))
    t = dt * np.arange(len(states))
    assert res.last_outside[0, 0] == t_final  # never settles to a nanometre
    assert res.last_outside[0, 1] == 0 and res.last_outside[0, 5] == 0  # not tracked
    assert res.last_outside[0, 4] == 0  # never outside a 10 rad band
    for i in (2, 3):
        outside = np.abs(states[:, i]) > band[i]
        k = np.flatnonzero(outside)[-1]
        assert 0 < k < len(t) - 1
        # Exact crossing of the piecewise-smooth trajectory inside step k (DOP853 + event).
        edge = np.sign(states[k, i]) * band[i]
        u = float(-K_lqr @ states[k])
        sol = solve_ivp(
            lambda s, x, u=u: plant.dynamics(x, u),
            (t[k], t[k + 1]),
            states[k],
            method="DOP853",
            rtol=1e-12,
            atol=1e-14,
            events=lambda s, x, i=i, edge=edge: x[i] - edge,
        )
        t_cross = sol.t_events[0][0]
        # Linear interpolation between step ends: error O(dt^2), far below dt.
        assert abs(res.last_outside[0, i] - t_cross) < 0.02 * dt


# ------------------------------------------------------------------ rows and stops
def test_rows_are_independent_of_each_other_and_of_threads(K_lqr):
    rng = np.random.default_rng(7)
    n = 7
    base = np.array(Params().as_tuple())
    params = base * rng.uniform(0.9, 1.1, (n, 13))
    params[:, 10:] = rng.uniform(0.0, 0.01, (n, 3))  # frictions
    K = K_lqr * rng.uniform(0.8, 1.2, (n, 6))
    x0 = rng.uniform(-0.15, 0.15, (n, 6))
    x_ref = np.zeros((n, 6))
    x_ref[:, 0] = rng.uniform(-0.2, 0.2, n)
    q_diag, r = rng.uniform(0, 2, (n, 6)), rng.uniform(0.1, 1, n)
    K[3] = 1e9  # a diverging row among them
    kw = dict(t_final=1.5, fall_angle=np.inf, band=np.full(6, 0.02))
    batch = simulate_batch(**batch_keywords(params=params, K=K, x0=x0, x_ref=x_ref, q_diag=q_diag, r=r, **kw))
    assert batch.status[3] == DIVERGED
    for name in ("t_end", "x_final", "max_abs_u", "effort", "itse", "quadratic", "last_outside"):
        assert np.all(np.isfinite(getattr(batch, name))), name
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        serial = simulate_batch(
            **batch_keywords(params=params, K=K, x0=x0, x_ref=x_ref, q_diag=q_diag, r=r, **kw)
        )
    finally:
        numba.set_num_threads(threads)
    for i in range(n):
        alone = simulate_batch(
            **batch_keywords(
                params=params[i], K=K[i], x0=x0[i], x_ref=x_ref[i], q_diag=q_diag[i], r=r[i], **kw
            )
        )
        for name in (
            "status",
            "t_end",
            "x_final",
            "max_abs_u",
            "effort",
            "itse",
            "quadratic",
            "last_outside",
        ):
            np.testing.assert_array_equal(getattr(batch, name)[i], getattr(alone, name)[0])
            np.testing.assert_array_equal(getattr(batch, name)[i], getattr(serial, name)[i])


def test_falling_row_stops_at_the_fall(plant):
    x0 = np.array([0.0, 0.0, 0.3, 0.0, 0.2, 0.0])
    dt = 1e-3

    def fall(t, x):
        return np.pi / 2 - max(abs(x[2]), abs(x[4]))

    fall.terminal = True
    t_fall = dop853(lambda t, x: plant.dynamics(x), x0, 5.0, events=fall).t_events[0][0]
    res = simulate_batch(Params(), AffineLaw(K=np.zeros(6)), np.stack([x0, np.zeros(6)]), 5.0, dt=dt)
    assert res.status_names() == ["fell", "completed"]
    assert t_fall < res.t_end[0] <= t_fall + dt + 1e-9
    assert max(abs(res.x_final[0, 2]), abs(res.x_final[0, 4])) > np.pi / 2
    assert res.t_end[1] == 5.0 and np.all(res.x_final[1] == 0)  # the equilibrium stays put


def test_absurd_gain_diverges_at_once():
    x0 = np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.0])
    res = simulate_batch(
        Params(), AffineLaw(K=np.full(6, 1e9)), x0, 1000.0, limits=BatchLimits(fall_angle=np.inf)
    )
    assert res.status[0] == DIVERGED
    assert res.t_end[0] < 0.1  # stopped after a few of the 10^6 steps
    assert np.all(np.isfinite(res.x_final)) and np.isfinite(res.itse[0])
    fell = simulate_batch(Params(), AffineLaw(K=np.full(6, 1e9)), x0, 1000.0)
    assert fell.status[0] in (FELL, DIVERGED) and fell.t_end[0] < 0.1


def test_track_limit_on_a_coasting_cart():
    # Upright and at rest in the pendulum's frame: the cart coasts at 1 m/s, x(t) = t exactly.
    x0 = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    res = simulate_batch(
        Params(), AffineLaw(K=np.zeros(6)), x0, 2.0, dt=1e-3, limits=BatchLimits(x_max=0.5005)
    )
    assert res.status[0] == LEFT_TRACK
    assert res.t_end[0] == pytest.approx(0.501, abs=1e-12)  # the first step end past 0.5005 m
    assert res.x_final[0, 0] == pytest.approx(res.t_end[0], abs=1e-12)


def test_saturation_caps_the_force(plant, K_lqr):
    x0 = np.array([0.0, 0.0, 0.05, 0.0, -0.03, 0.0])  # LQR asks for 11.4 N at t = 0
    free = simulate_batch(Params(), AffineLaw(K=K_lqr), x0, 2.0)
    assert free.max_abs_u[0] == pytest.approx(abs(K_lqr @ x0), rel=1e-12)
    capped = simulate_batch(Params(), AffineLaw(K=K_lqr), x0, 2.0, limits=BatchLimits(u_max=8.0))
    assert capped.status[0] == COMPLETED and capped.max_abs_u[0] == 8.0
    ref, forces = numpy_rk4(plant, K_lqr, x0, [1e-3] * 2000, u_max=8.0)
    assert np.sum(np.abs(forces) == 8.0) > 10  # saturated for a while
    np.testing.assert_allclose(capped.x_final[0], ref[-1], rtol=0, atol=1e-12)
    assert capped.effort[0] == pytest.approx(np.sum(forces**2) * 1e-3, rel=1e-12)


def test_settle_tol_stops_at_the_first_settled_step(plant, K_lqr):
    x_ref = np.array([0.05, 0, 0, 0, 0, 0])
    tol, dt = 2e-3, 1e-3
    res = simulate_batch(
        Params(), AffineLaw(K=K_lqr, x_ref=x_ref), X0, 20.0, dt=dt, limits=BatchLimits(settle_tol=tol)
    )
    states, _ = numpy_rk4(plant, K_lqr, X0, [dt] * round(res.t_end[0] / dt + 5), x_ref=x_ref)
    settled = (np.abs(states - x_ref).max(axis=1) < tol) & (np.abs(states[:, [1, 3, 5]]).max(axis=1) < tol)
    assert res.status[0] == COMPLETED and 1.0 < res.t_end[0] < 20.0
    assert res.t_end[0] == pytest.approx(dt * np.argmax(settled), abs=1e-9)
    full = simulate_batch(Params(), AffineLaw(K=K_lqr, x_ref=x_ref), X0, res.t_end[0] + 1.0, dt=dt)
    t_e = res.t_end[0]
    assert 0 < full.itse[0] - res.itse[0] < 3 * tol**2 * ((t_e + 1) ** 2 - t_e**2) / 2


def test_outputs_not_requested_are_nan_and_status_names():
    res = simulate_batch(Params(), AffineLaw(K=np.zeros(6)), np.zeros((3, 6)), 0.01)
    assert res.status.dtype == np.int8 and res.x_final.shape == (3, 6)
    assert np.all(np.isnan(res.quadratic)) and np.all(np.isnan(res.last_outside))
    assert res.status_names() == [STATUS_NAMES[0]] * 3
    only_r = simulate_batch(
        Params(), AffineLaw(K=np.ones(6)), np.full(6, 0.01), 0.01, costs=BatchCosts(r=2.0)
    )
    assert only_r.quadratic[0] == pytest.approx(2.0 * only_r.effort[0], rel=1e-12)


def test_gain_in_batched_care_layout(K_lqr):
    K = np.stack([K_lqr, 0.9 * K_lqr])
    a = simulate_batch(Params(), AffineLaw(K=K[:, None, :]), X0, 0.2)
    b = simulate_batch(Params(), AffineLaw(K=K), X0, 0.2)
    np.testing.assert_array_equal(a.x_final, b.x_final)


# ------------------------------------------------------------------ the ideal-loop kernel
def stop_mix(K_lqr, n, seed):
    """n rows that stop every way at different times: settled, fell, left, diverged, ran out."""
    rng = np.random.default_rng(seed)
    K = K_lqr * rng.uniform(0.5, 1.5, (n, 6))
    x0 = rng.uniform(-0.1, 0.1, (n, 6))
    x0[::7, 2] = rng.uniform(0.5, 1.2, len(x0[::7]))  # some fall
    K[::11] = 0.0  # open loop: falls
    K[5::13] = 1.7e308  # an infinite force at once: diverged at t = 0
    x0[5::13, 1] = 2.0
    x0[3::17, 1] = 3.0  # some leave the track
    x0[9::19, 2] = 2.0  # fallen at t = 0
    return K, x0


def test_ideal_kernel_matches_the_block_kernel(K_lqr, monkeypatch):
    """Rows without rig effects take the ideal-loop kernel: same numbers as the block kernel."""
    n = 90
    K, x0 = stop_mix(K_lqr, n, 3)
    rng = np.random.default_rng(4)
    params = np.array(Params().as_tuple()) * rng.uniform(0.9, 1.1, (n, 13))
    x_ref = np.zeros((n, 6))
    x_ref[:, 0] = rng.uniform(-0.1, 0.1, n)
    kw = dict(
        t_final=1.2005,
        x_ref=x_ref,
        x_max=0.6,
        q_diag=rng.uniform(0, 2, (n, 6)),
        r=rng.uniform(0.1, 1, n),
        band=np.array([0.01, np.inf, 0.02, np.inf, 0.02, 0.5]),
        settle_tol=5e-3,
        u_eq=rng.uniform(-0.1, 0.1, n),
    )
    for p, u_max in ((Params(), None), (params, None), (Params(), 40.0)):
        ideal = simulate_batch(**batch_keywords(params=p, K=K, x0=x0, u_max=u_max, **kw))
        monkeypatch.setattr(batch_module, "IDEAL_LOOP", False)  # every row: the block kernel
        block = simulate_batch(**batch_keywords(params=p, K=K, x0=x0, u_max=u_max, **kw))
        monkeypatch.undo()
        if u_max is None:
            assert set(ideal.status_names()) == set(STATUS_NAMES)
        else:
            assert np.sum(ideal.max_abs_u == u_max) > 10
        np.testing.assert_array_equal(ideal.status, block.status)
        np.testing.assert_array_equal(ideal.t_end, block.t_end)
        for name in ("x_final", "max_abs_u", "effort", "itse", "quadratic", "last_outside"):
            np.testing.assert_allclose(
                getattr(ideal, name), getattr(block, name), rtol=1e-12, atol=1e-15, err_msg=name
            )


def test_ideal_rows_refilled_and_packed_are_each_row_alone(K_lqr):
    """More rows than lanes per thread, stopping at different times: each row as if alone."""
    n = 150
    K, x0 = stop_mix(K_lqr, n, 5)
    kw = dict(t_final=0.8, band=np.full(6, 0.02), settle_tol=1e-2, x_max=0.5)
    batch = simulate_batch(**batch_keywords(params=Params(), K=K, x0=x0, **kw))
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        serial = simulate_batch(**batch_keywords(params=Params(), K=K, x0=x0, **kw))
    finally:
        numba.set_num_threads(threads)
    assert len(set(batch.t_end)) > 20 and set(batch.status_names()) == set(STATUS_NAMES)
    for i in range(n):
        alone = simulate_batch(**batch_keywords(params=Params(), K=K[i], x0=x0[i], **kw))
        for name in ("status", "t_end", "x_final", "max_abs_u", "effort", "itse", "last_outside"):
            np.testing.assert_array_equal(getattr(batch, name)[i], getattr(alone, name)[0])
            np.testing.assert_array_equal(getattr(batch, name)[i], getattr(serial, name)[i])


def test_rows_with_and_without_effects_in_one_batch(K_lqr):
    """A batch mixing rig-effect rows (block kernel) and ideal rows gives each row's own run."""
    x0 = np.stack([X0, -X0, 0.5 * X0, X0])
    delay, tau = np.array([0.0, 3e-3, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 0.02])
    kw = dict(t_final=1.0, u_max=RIG_U_MAX, q_diag=RIG_Q, r=RIG_R)
    mixed = simulate_batch(
        **batch_keywords(params=Params(), K=K_lqr, x0=x0, delay=delay, actuator_tau=tau, **kw)
    )
    for i in range(4):
        alone = simulate_batch(
            **batch_keywords(params=Params(), K=K_lqr, x0=x0[i], delay=delay[i], actuator_tau=tau[i], **kw)
        )
        for name in ("status", "t_end", "x_final", "max_abs_u", "effort", "itse", "quadratic"):
            np.testing.assert_array_equal(getattr(mixed, name)[i], getattr(alone, name)[0])


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(K=np.zeros(5)), "K must have shape"),
        (dict(x0=np.zeros((2, 3))), "x0 must have shape"),
        (dict(x0=np.array([np.nan, 0, 0, 0, 0, 0])), "x0 contains NaN"),
        (dict(K=np.zeros((3, 6)), x0=np.zeros((4, 6))), "row counts differ"),
        (dict(t_final=0.0), "t_final must be > 0 s"),
        (dict(t_final=np.inf), r"t_final must be > 0 s \(a finite number\)"),
        (dict(dt=-1e-3), "dt must be"),
        (dict(t_final=1e6, dt=1e-3), "increase dt"),
        (dict(u_max=0.0), "u_max must be"),
        (dict(x_max=np.nan), "x_max must be"),
        (dict(fall_angle=-1.0), "fall_angle must be"),
        (dict(settle_tol=0.0), "settle_tol must be"),
        (dict(error_weight=(1, 0, 1)), "error_weight must be 6 numbers"),
        (dict(error_weight=(1, 0, -1, 0, 1, 0)), "error_weight must be 6 numbers"),
        (dict(q_diag=-np.ones(6)), "q_diag must be >= 0"),
        (dict(r=np.ones((2, 2))), "r must have shape"),
        (dict(band=np.full(5, 0.1)), "band must be 6 numbers"),
        (dict(params=np.ones(12)), "params must have shape"),
        (dict(q_diag=-np.ones((3, 6))), "q_diag must be >= 0 .* got -1$"),
        (dict(sample_time=0.0), "sample_time must be > 0 s"),
        (dict(sample_time=-5e-3), "sample_time must be > 0 s"),
        (dict(delay=-1e-3), "delay must be >= 0 s"),
        (dict(delay=[0.0, 1.0], x0=np.zeros((2, 6))), "delay 1 s is not shorter than t_final 1 s"),
        (dict(delay=np.ones((2, 2))), "delay must have shape"),
        (dict(actuator_tau=-0.01), "actuator_tau must be >= 0 s"),
        (dict(actuator_tau=np.nan), "actuator_tau contains NaN"),
        (dict(counts_per_rev=100.5), "counts_per_rev must be a whole number"),
        (dict(cart_resolution=-1e-4), "cart_resolution must be >= 0 m"),
        (dict(noise=np.zeros((1, 10, 3))), r"noise must have shape \(n, 1000, 3\)"),
        (dict(noise=np.zeros((1, 1000, 3)), sample_time=5e-3), r"noise must have shape \(n, 200, 3"),
        (dict(noise=np.zeros((1000, 3))), "noise must be a finite array"),
        (dict(noise=np.full((1, 1000, 3), np.nan)), "noise must be a finite array"),
        (dict(noise=np.zeros((3, 1000, 3)), x0=np.zeros((2, 6))), "row counts differ"),
        (dict(noise=np.zeros((1, 1000, 3)), noise_std=(1e-3, 0, 0)), "either noise"),
        (dict(noise_std=(1e-3, 0, 0), seeds=1.5), "seeds must be whole numbers"),
        (dict(noise_std=(1e-3, 0, 0), seeds=-1), "seeds must be whole numbers"),
        (dict(noise_std=(-1e-3, 0, 0), seeds=1), "noise_std must be >= 0"),
        (dict(noise_std=(1e-3, 0), seeds=1), "noise_std must have shape"),
    ],
)
def test_bad_input_raises_value_error(kwargs, match):
    call = dict(params=Params(), K=np.zeros(6), x0=np.zeros(6), t_final=1.0)
    call.update(kwargs)
    with pytest.raises(ValueError, match=match) as info:
        simulate_batch(**batch_keywords(**call))
    assert "\n" not in str(info.value)  # one line


def test_bad_parameter_row_is_named():
    rows = np.tile(np.array(Params().as_tuple()), (3, 1))
    rows[2, 1] = -0.5
    with pytest.raises(ParameterError, match=r"params row 2: parameter m1=-0.5"):
        simulate_batch(rows, AffineLaw(K=np.zeros(6)), np.zeros(6), 1.0)


# ------------------------------------------------------------------ rig effects
TS = 5e-3  # controller period of the rig cases (the kernel step is dt = 1 ms)
RIG_T = 1.2  # quantised loops amplify rounding at the open-loop rate (~8 / s): keep it short
RIG_X0 = np.array([0.0, 0.0, 0.03, 0.0, -0.02, 0.1])  # first command 4.8 N, 7.3 N if measured
RIG_REF = np.array([0.1, 0, 0, 0, 0, 0])
RIG_Q, RIG_R, RIG_U_MAX, RIG_X_MAX = np.array([1.0, 0.5, 2.0, 0.1, 3.0, 0.2]), 0.7, 10.0, 1.0
NOISE_STD = (2e-4, 5e-4, 5e-4)
ALL = dict(
    noise_std=NOISE_STD, seed=5, counts_per_rev=4096, cart_resolution=1e-4, delay=2e-3, actuator_tau=0.01
)
RIG_CASES = {  # name: (RigEffects keywords besides sample_time, initial cart velocity)
    "sampling": ({}, 0.0),
    "noise": (dict(noise_std=NOISE_STD, seed=3), 0.0),
    "angle_encoders": (dict(counts_per_rev=4096), 0.0),
    "cart_encoder": (dict(cart_resolution=1e-4), 0.0),
    "delay": (dict(delay=2e-3), 0.0),
    "delay_past_a_sample": (dict(delay=6.6e-3), 0.0),  # 6.6 steps: rounded to 7
    "actuator_lag": (dict(actuator_tau=0.01), 0.0),
    "all": (ALL, 0.0),
    "all_leaves_track": ({**ALL, "seed": 6}, 2.5),
    "long_delay_falls": (dict(delay=0.06), 0.0),
    "force_noise": (dict(force_noise_std=0.5, seed=4), 0.0),
    "response": (dict(response=0.4), 0.0),
    "pushes": (dict(pushes=((0.2, 0.3, 1, 0.4), (0.5, 0.55, 0, 3.0), (0.6, 0.7, 2, -0.2))), 0.0),
    "velocity_filter": (dict(noise_std=NOISE_STD, seed=3, velocity_tau=0.02), 0.0),
}


def batch_effects(cases: list[dict], sample_time: float = TS) -> BatchEffects:
    """The batch's effects of rows with the RigEffects keywords ``cases``, one RigEffects each."""
    return BatchEffects.of([RigEffects(sample_time=sample_time, **case) for case in cases])


def rig_x0(cart_velocity: float) -> np.ndarray:
    return RIG_X0 + np.array([0.0, cart_velocity, 0, 0, 0, 0])


@pytest.fixture(scope="module")
def rig_batch(K_lqr):
    """All RIG_CASES as the rows of one batch (mixed effects), and its keyword arguments."""
    x0 = np.stack([rig_x0(v) for _, v in RIG_CASES.values()])
    call = dict(
        params=Params(),
        law=AffineLaw(K=K_lqr, x_ref=RIG_REF),
        x0=x0,
        t_final=RIG_T,
        dt=1e-3,
        effects=batch_effects([effects for effects, _ in RIG_CASES.values()]),
        limits=BatchLimits(u_max=RIG_U_MAX, x_max=RIG_X_MAX),
        costs=BatchCosts(q_diag=RIG_Q, r=RIG_R),
    )
    return simulate_batch(**call), call


def assert_matches_rig(row, batch, traj):
    """Row ``row`` of a BatchResult against a rig Trajectory of the same run."""
    status = {"stabilized": COMPLETED, "not_settled": COMPLETED, "fell": FELL, "left_track": LEFT_TRACK}[
        traj.status
    ]
    assert batch.status[row] == status
    assert batch.t_end[row] == pytest.approx(traj.t[-1], abs=1e-12)
    np.testing.assert_allclose(batch.x_final[row], traj.x[-1], rtol=0, atol=1e-10)
    for name in ("effort", "itse", "quadratic"):
        assert getattr(batch, name)[row] == pytest.approx(traj.integrals[name], rel=1e-9), name
    assert batch.max_abs_u[row] == pytest.approx(np.abs(traj.u).max(), rel=1e-9)


@pytest.mark.parametrize("case", RIG_CASES)
def test_rig_effects_match_the_rig_loop(plant, K_lqr, rig_batch, case):
    """Each row of the mixed batch is the rig's run of its effects (final state to 1e-10)."""
    batch, _ = rig_batch
    effects, cart_velocity = RIG_CASES[case]
    traj = simulate(
        plant,
        StateFeedback(K=K_lqr[None, :]),
        rig_x0(cart_velocity),
        RIG_T,
        effects=RigEffects(sample_time=TS, **effects),
        x_ref=RIG_REF,
        u_max=RIG_U_MAX,
        x_max=RIG_X_MAX,
        dt_out=1e-3,
        dt=1e-3,
        cost_weights=(np.diag(RIG_Q), RIG_R),
    )  # dt_out = h: every force kept
    assert_matches_rig(list(RIG_CASES).index(case), batch, traj)


def test_rig_cases_cover_every_stop_and_saturation(rig_batch):
    batch, _ = rig_batch
    names = dict(zip(RIG_CASES, batch.status_names(), strict=True))
    assert names["all_leaves_track"] == "left_track" and names["long_delay_falls"] == "fell"
    assert names["all"] == "completed" and batch.t_end[list(RIG_CASES).index("all")] == RIG_T
    saturated = dict(zip(RIG_CASES, batch.max_abs_u == RIG_U_MAX, strict=True))
    assert saturated["angle_encoders"] and saturated["long_delay_falls"]


def test_sample_time_not_a_multiple_of_dt_matches_the_rig(plant, K_lqr):
    """Ts = 4 ms with dt = 1.5 ms: three steps of 4/3 ms per sample, all effects on."""
    effects = {**ALL, "delay": 3.5e-3}  # 2.625 steps: rounded to 3
    traj = simulate(
        plant,
        StateFeedback(K=K_lqr[None, :]),
        RIG_X0,
        RIG_T,
        effects=RigEffects(sample_time=4e-3, **effects),
        x_ref=RIG_REF,
        u_max=RIG_U_MAX,
        dt_out=4e-3 / 3,
        dt=1.5e-3,
        cost_weights=(np.diag(RIG_Q), RIG_R),
    )
    batch = simulate_batch(
        Params(),
        AffineLaw(K=K_lqr, x_ref=RIG_REF),
        RIG_X0,
        RIG_T,
        dt=1.5e-3,
        effects=batch_effects([effects], 4e-3),
        limits=BatchLimits(u_max=RIG_U_MAX),
        costs=BatchCosts(q_diag=RIG_Q, r=RIG_R),
    )
    assert_matches_rig(0, batch, traj)


def test_mixed_effect_rows_are_independent(rig_batch):
    batch, call = rig_batch
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        serial = simulate_batch(**call)
    finally:
        numba.set_num_threads(threads)
    for i, (effects, _) in enumerate(RIG_CASES.values()):
        alone = simulate_batch(**{**call, "x0": call["x0"][i], "effects": batch_effects([effects])})
        for name in ("status", "t_end", "x_final", "max_abs_u", "effort", "itse", "quadratic"):
            np.testing.assert_array_equal(getattr(batch, name)[i], getattr(alone, name)[0])
            np.testing.assert_array_equal(getattr(batch, name)[i], getattr(serial, name)[i])


def test_seeded_noise_is_the_rigs_sequence_of_draws(K_lqr):
    """NumPy's Generator gives one (S, 3) block the values of S successive (3,) draws."""
    n_samples = round(RIG_T / TS)
    seeds, std = np.array([3, 11]), np.array([[1e-3, 2e-3, 3e-3], [4e-3, 0.0, 1e-2]])
    drawn = []
    for seed, s in zip(seeds, std, strict=True):
        rng = np.random.default_rng(seed)
        drawn.append([rng.normal(0.0, 1.0, 3) * s for _ in range(n_samples)])  # the rig's draws
    drawn = np.array(drawn)
    block = np.random.default_rng(3).normal(0.0, 1.0, (n_samples, 3)) * std[0]
    np.testing.assert_array_equal(block, drawn[0])
    kw = dict(params=Params(), K=K_lqr, x0=X0, t_final=RIG_T, sample_time=TS, u_max=RIG_U_MAX)
    from_seeds = simulate_batch(**batch_keywords(noise_std=std, seeds=seeds, **kw))
    given = simulate_batch(**batch_keywords(noise=drawn, **kw))
    np.testing.assert_array_equal(from_seeds.x_final, given.x_final)
    assert not np.array_equal(from_seeds.x_final[0], from_seeds.x_final[1])
    shared = simulate_batch(**batch_keywords(noise=drawn[:1], **kw))  # one block for every row
    np.testing.assert_array_equal(shared.x_final[0], given.x_final[0])


def test_effects_switched_off_are_the_ideal_loop(K_lqr):
    x0 = np.stack([X0, -X0])
    ideal = simulate_batch(Params(), AffineLaw(K=K_lqr), x0, 1.0, limits=BatchLimits(u_max=RIG_U_MAX))
    off = simulate_batch(
        Params(),
        AffineLaw(K=K_lqr),
        x0,
        1.0,
        effects=BatchEffects(
            sample_time=1e-3,
            delay=0.0,
            actuator_tau=[0.0, 0.0],
            noise_std=np.zeros(3),
            seed=[1, 2],
            counts_per_rev=0,
            cart_resolution=None,
        ),
        limits=BatchLimits(u_max=RIG_U_MAX),
    )
    for name in ("status", "t_end", "x_final", "max_abs_u", "effort", "itse"):
        np.testing.assert_array_equal(getattr(off, name), getattr(ideal, name))


# ------------------------------------------------------------------ the law: u_eq, feedback
TV_T = 2.5  # a swing-like schedule: the knots follow a recovery from a large tilt


@pytest.fixture(scope="module")
def swing_plan(plant, K_lqr):
    """TimeVaryingFeedback whose x_ref, u_ff follow a nonlinear recovery from 0.2 rad and
    whose gain varies by +-40 % over the plan; knots every 50 ms (DOP853, independent)."""
    x_start = np.array([0.0, 0.0, 0.2, 0.0, -0.12, 0.0])
    t = np.linspace(0.0, 2.0, 41)
    sol = solve_ivp(
        lambda s, x: plant.dynamics(x, -K_lqr @ x),
        (0, 2.0),
        x_start,
        method="DOP853",
        rtol=1e-10,
        atol=1e-12,
        t_eval=t,
    )
    x_plan = sol.y.T
    u_ff = -x_plan @ K_lqr
    K = K_lqr[None, :] * (1.0 + 0.4 * np.sin(3.0 * t))[:, None]
    return x_start, TimeVaryingFeedback(t, K, u_ff, x_plan)


def perturbed_rows(x_start, n=4):
    rng = np.random.default_rng(11)
    x0 = x_start + rng.normal(0.0, 0.02, (n, 6))
    params = np.array(Params().as_tuple()) * rng.uniform(0.95, 1.05, (n, 13))
    return x0, params


def test_time_varying_feedback_matches_simulate(swing_plan):
    x_start, tvf = swing_plan
    x0, params = perturbed_rows(x_start)
    assert np.ptp(tvf.K[:, 0, 2]) > 0.5 * abs(tvf.K[0, 0, 2]) and np.ptp(tvf.u_ff) > 10
    res = simulate_batch(params, AffineLaw(feedback=tvf), x0, TV_T, dt=1e-3)
    for i in range(len(x0)):
        traj = simulate(
            DoublePendulumCart(Params(*params[i])), tvf, x0[i], TV_T, method="rk4", dt=1e-3, dt_out=1e-3
        )
        assert res.status[i] == COMPLETED and traj.status in ("stabilized", "not_settled")
        np.testing.assert_allclose(res.x_final[i], traj.x[-1], rtol=0, atol=1e-9)
        assert res.effort[i] == pytest.approx(traj.integrals["effort"], rel=1e-9)
        assert res.itse[i] == pytest.approx(traj.integrals["itse"], rel=1e-9)
        assert res.max_abs_u[i] == pytest.approx(np.abs(traj.u).max(), rel=1e-9)


def test_time_varying_feedback_with_sampling_and_delay_matches_the_rig(swing_plan):
    x_start, tvf = swing_plan
    sampled = TimeVaryingFeedback(tvf.t, tvf.K, tvf.u_ff, tvf.x_plan, sample_time=TS)
    x0, params = perturbed_rows(x_start, 3)
    res = simulate_batch(
        params,
        AffineLaw(feedback=sampled),
        x0,
        TV_T,
        dt=1e-3,
        effects=BatchEffects(delay=2e-3),
        limits=BatchLimits(u_max=60.0),
    )
    for i in range(len(x0)):
        traj = simulate(
            DoublePendulumCart(Params(*params[i])),
            sampled,
            x0[i],
            TV_T,
            effects=RigEffects(sample_time=TS, delay=2e-3),
            u_max=60.0,
            dt=1e-3,
            dt_out=1e-3,
        )
        np.testing.assert_allclose(res.x_final[i], traj.x[-1], rtol=0, atol=1e-9)
        assert res.itse[i] == pytest.approx(traj.integrals["itse"], rel=1e-9)
        assert res.effort[i] == pytest.approx(traj.integrals["effort"], rel=1e-9)


def test_constant_table_is_the_constant_law(K_lqr):
    ref = np.array([0.1, 0, 0, 0, 0, 0])
    tvf = TimeVaryingFeedback.from_state_feedback(StateFeedback(K=K_lqr[None, :], x_ref=ref))
    x0 = np.stack([X0, -X0, 0.5 * X0])
    kw = dict(t_final=2.0, band=np.full(6, 0.01), settle_tol=1e-4)
    table = simulate_batch(**batch_keywords(params=Params(), K=None, x0=x0, feedback=tvf, **kw))
    gain = simulate_batch(**batch_keywords(params=Params(), K=K_lqr, x0=x0, x_ref=ref, **kw))
    for name in ("status", "t_end", "x_final", "max_abs_u", "effort", "itse", "last_outside"):
        np.testing.assert_array_equal(getattr(table, name), getattr(gain, name))


def test_u_eq_is_applied(plant, K_lqr):
    """A constant feed-forward force against simulate of a StateFeedback with the same u_eq."""
    u_eq = np.array([0.0, 1.5, -3.0])
    res = simulate_batch(Params(), AffineLaw(K=K_lqr, u_eq=u_eq), X0, 1.5)
    for i, u in enumerate(u_eq):
        traj = simulate(plant, StateFeedback(K=K_lqr[None, :], u_eq=float(u)), X0, 1.5, method="rk4", dt=1e-3)
        np.testing.assert_allclose(res.x_final[i], traj.x[-1], rtol=0, atol=1e-11)
    assert np.abs(res.x_final[1] - res.x_final[0]).max() > 1e-3  # it matters


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(K=np.zeros(6), feedback="lqr"), "feedback must be a TimeVaryingFeedback"),
        (dict(K=None), "give K"),
        (dict(u_eq=np.ones((2, 2))), "u_eq must have shape"),
    ],
)
def test_bad_law_raises(kwargs, match):
    call = dict(params=Params(), K=np.zeros(6), x0=np.zeros(6), t_final=1.0)
    call.update(kwargs)
    with pytest.raises(ConfigError, match=match):
        simulate_batch(**batch_keywords(**call))


def test_feedback_excludes_the_constant_law(swing_plan):
    _, tvf = swing_plan
    with pytest.raises(ConfigError, match="either feedback or K"):
        simulate_batch(Params(), AffineLaw(K=np.zeros(6), feedback=tvf), np.zeros(6), 1.0)
    with pytest.raises(ConfigError, match=r"sample_time 0\.002 s differs"):
        simulate_batch(
            Params(),
            AffineLaw(feedback=TimeVaryingFeedback(tvf.t, tvf.K, tvf.u_ff, tvf.x_plan, 5e-3)),
            np.zeros(6),
            1.0,
            effects=BatchEffects(sample_time=2e-3),
        )


# ------------------------------------------------------------------ bounds
def test_too_much_work_is_refused_before_running():
    with pytest.raises(ConfigError, match=r"10000 rows x 1e\+08 steps|integration steps.*chunks"):
        simulate_batch(Params(), AffineLaw(K=np.zeros(6)), np.zeros((10_000, 6)), 1e5, dt=1e-3)


def test_too_much_noise_memory_is_refused_before_drawing():
    n = 10_000
    with pytest.raises(ConfigError, match=r"memory.*fewer rows per call"):
        simulate_batch(
            Params(),
            AffineLaw(K=np.zeros(6)),
            np.zeros((n, 6)),
            1e3,
            dt=1e-3,
            effects=BatchEffects(noise_std=(1e-4, 1e-3, 1e-3), seed=np.arange(n)),
        )


# ------------------------------------------------------------------ the compiled cache
BATCH_PACKAGE = Path(batch_module.__file__).parent


def _runtime_package_imports(tree: ast.AST) -> set[str]:
    """Modules of the batch package imported outside ``if TYPE_CHECKING:`` blocks."""
    found, stack = set(), [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            continue
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("dipcontrol.sim.batch."):
            found.add(node.module.rsplit(".", 1)[1])
        stack.extend(ast.iter_child_nodes(node))
    return found


def _uses_numba_compilation(tree: ast.AST) -> bool:
    """Whether a module calls or decorates with ``numba.njit``, ``njit`` or ``overload``."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr == "njit":
            return True
        if isinstance(node, ast.Name) and node.id in ("njit", "overload"):
            return True
    return False


def test_cache_key_covers_every_module_the_kernels_compile():
    """COMPILED_MODULES is the set of package modules with jitted code and what they import."""
    trees = {p.stem: ast.parse(p.read_text(encoding="utf-8")) for p in BATCH_PACKAGE.glob("*.py")}
    jitted = {name for name, tree in trees.items() if _uses_numba_compilation(tree)}
    assert {"physics", "bands", "block_kernel", "ideal_kernel"} <= jitted  # the checker sees them
    covered, todo = set(), list(jitted)
    while todo:  # the jitted modules and the package modules they take constants and code from
        name = todo.pop()
        if name not in covered:
            covered.add(name)
            todo.extend(_runtime_package_imports(trees[name]))
    assert set(COMPILED_MODULES) == covered
    assert set(compiled_sources()) == {
        *(f"sim/batch/{name}.py" for name in COMPILED_MODULES),
        "model/_generated.py",
        "model/plant.py:solve_symmetric3",
        "sim/rig.py:velocity_estimate",
    }


def test_cache_key_changes_when_any_compiled_source_changes():
    sources = compiled_sources()
    key = cache_key(sources)
    assert key == physics_key() == cache_key(dict(reversed(sources.items())))  # order-free
    for name, text in sources.items():
        assert cache_key({**sources, name: text.replace("\n", "\n ", 1)}) != key, name
    assert "def mass_matrix" in sources["model/_generated.py"]
    assert "def solve_symmetric3" in sources["model/plant.py:solve_symmetric3"]
    assert "def velocity_estimate" in sources["sim/rig.py:velocity_estimate"]


def test_both_kernels_close_over_the_cache_key():
    """The key is a closure cell of each compiled kernel (so it enters Numba's cache index)."""
    for kernel in (block_kernel.KERNEL, ideal_kernel.KERNEL):
        assert physics_key() in [cell.cell_contents for cell in kernel.py_func.__closure__]


def test_the_batch_codes_name_the_simulators_failures():
    """One vocabulary: a code's name is the status simulate gives the same failure."""
    from dipcontrol.sim.outcome import FAILURES

    assert ("completed", *FAILURES) == STATUS_NAMES
    assert [STATUS_NAMES[c] for c in (FELL, LEFT_TRACK, DIVERGED)] == ["fell", "left_track", "diverged"]


# ------------------------------------------------------------------ the previous release's spellings
TVF = TimeVaryingFeedback.from_state_feedback(StateFeedback(K=np.ones((1, 6))))
OLD_SPELLINGS = {  # loose keyword: (its value, simulate_batch's keywords of the new spelling)
    "K": (np.zeros(6), {"law": AffineLaw(K=np.zeros(6))}),
    "feedback": (TVF, {"law": AffineLaw(feedback=TVF)}),
    "x_ref": (RIG_REF, {"law": AffineLaw(K=np.zeros(6), x_ref=RIG_REF)}),
    "u_eq": (0.5, {"law": AffineLaw(K=np.zeros(6), u_eq=0.5)}),
    "u_max": (0.2, {"limits": BatchLimits(u_max=0.2)}),
    "x_max": (0.001, {"limits": BatchLimits(x_max=0.001)}),
    "fall_angle": (0.05, {"limits": BatchLimits(fall_angle=0.05)}),
    "settle_tol": (1.0, {"limits": BatchLimits(settle_tol=1.0)}),
    "error_weight": (np.ones(6), {"costs": BatchCosts(error_weight=np.ones(6))}),
    "q_diag": (np.ones(6), {"costs": BatchCosts(q_diag=np.ones(6))}),
    "r": (2.0, {"costs": BatchCosts(r=2.0)}),
    "band": (np.full(6, 0.01), {"costs": BatchCosts(band=np.full(6, 0.01))}),
    "sample_time": (2e-3, {"effects": BatchEffects(sample_time=2e-3)}),
    "delay": (2e-3, {"effects": BatchEffects(delay=2e-3)}),
    "actuator_tau": (0.01, {"effects": BatchEffects(actuator_tau=0.01)}),
    "noise": (np.full((1, 100, 3), 1e-3), {"effects": BatchEffects(noise=np.full((1, 100, 3), 1e-3))}),
    "noise_std": ((1e-3, 1e-3, 1e-3), {"effects": BatchEffects(noise_std=(1e-3, 1e-3, 1e-3))}),
    "seeds": (3, {"effects": BatchEffects(seed=3)}),
    "counts_per_rev": (512, {"effects": BatchEffects(counts_per_rev=512)}),
    "cart_resolution": (1e-3, {"effects": BatchEffects(cart_resolution=1e-3)}),
    "force_noise": (np.full(100, 0.5), {"effects": BatchEffects(force_noise=np.full(100, 0.5))}),
    "response": (0.5, {"effects": BatchEffects(response=0.5)}),
    "pushes": ([[0.01, 0.05, 1.0, 0.2]], {"effects": BatchEffects(pushes=[[0.01, 0.05, 1.0, 0.2]])}),
}


def test_every_loose_keyword_has_a_case():
    assert set(OLD_SPELLINGS) == {k for names in batch_module.DEPRECATED_KEYWORDS.values() for k in names}


@pytest.mark.parametrize("name", OLD_SPELLINGS)
def test_a_loose_keyword_still_works_with_a_deprecation_warning(name):
    """The previous release's keyword gives the run of the new spelling, and warns once."""
    value, new = OLD_SPELLINGS[name]
    gain = {} if name in ("K", "feedback") else {"K": np.zeros(6)}  # the law's other loose keyword
    law = {"law": AffineLaw(K=np.zeros(6))} if name not in batch_module.DEPRECATED_KEYWORDS["law"] else gain
    with pytest.warns(DeprecationWarning, match=rf"simulate_batch's (K, )?{name} is deprecated") as caught:
        old = simulate_batch(Params(), x0=X0, t_final=0.1, **law, **{name: value})
    assert len(caught) == 1 and caught[0].filename == __file__  # it points at the caller
    expected = simulate_batch(Params(), new.pop("law", AffineLaw(K=np.zeros(6))), X0, 0.1, **new)
    for field in ("status", "t_end", "x_final", "effort", "itse"):
        np.testing.assert_array_equal(getattr(old, field), getattr(expected, field), err_msg=field)


def test_a_gain_array_as_the_law_is_deprecated(K_lqr):
    with pytest.warns(DeprecationWarning, match="a gain array as law is deprecated"):
        old = simulate_batch(Params(), K_lqr, X0, 0.1)
    np.testing.assert_array_equal(old.x_final, simulate_batch(Params(), AffineLaw(K=K_lqr), X0, 0.1).x_final)
    with pytest.raises(ConfigError, match="give limits or its loose keywords"):
        simulate_batch(Params(), AffineLaw(K=K_lqr), X0, 0.1, limits=BatchLimits(), u_max=1.0)
