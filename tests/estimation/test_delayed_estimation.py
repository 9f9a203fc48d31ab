"""The delay-aware extended Kalman filter and its predictor against an independent integration of
a plant whose command acts a whole number of samples late (SciPy's DOP853 per sample)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dipcontrol.errors import DesignError
from dipcontrol.estimation.delayed import DelayCompensated, DelayedInputEKF
from dipcontrol.estimation.ekf import ExtendedKalmanFilter
from dipcontrol.model.params import Params
from dipcontrol.model.plant import DoublePendulumCart

PARAMS = Params.preset("habib-ayankoso")
TS, STEPS = 0.005, 4  # a 20 ms delay
V = np.square([5e-4, 5e-3, 5e-3])


def delayed_run(n_samples: int):
    """States (n_samples + 1, 6) at the samples of the plant under commands u[k] (N) computed at
    sample k and acting from sample k + STEPS (0 before), each held over its sample."""
    plant = DoublePendulumCart(PARAMS)
    u = 3.0 * np.sin(np.arange(n_samples) * 0.05)
    x = np.array([0.0, 0.0, 0.2, 0.0, -0.1, 0.0])
    states = [x]
    for k in range(n_samples):
        acting = u[k - STEPS] if k >= STEPS else 0.0
        sol = solve_ivp(
            lambda t, z, a=acting: plant.dynamics(z, a), (0, TS), x, "DOP853", rtol=1e-12, atol=1e-12
        )
        x = sol.y[:, -1]
        states.append(x)
    return np.array(states), u


def filter_run(est, states, u):
    """Run ``est`` (started) on noise-free positions; the estimates update returns, per sample."""
    est = est.start()
    pred, out = states[0].copy(), []
    for k in range(len(u)):
        xhat = est.update(pred, states[k][0::2])
        out.append(xhat)
        pred = est.predict(xhat, u[k])
    return np.array(out)


def test_zero_delay_is_the_extended_kalman_filter_bit_for_bit():
    states, u = delayed_run(40)
    plain = filter_run(ExtendedKalmanFilter(PARAMS, V, TS), states, 0 * u)
    for look_ahead in (True, False):
        delayed = filter_run(DelayedInputEKF(PARAMS, V, TS, 0.0, look_ahead=look_ahead), states, 0 * u)
        np.testing.assert_array_equal(delayed, plain)


def test_the_delay_aware_filter_follows_the_delayed_plant_and_looks_ahead_to_t_plus_d():
    """Noise-free sensors: the filter that knows the delay tracks the state to the model's accuracy,
    the plain filter (the command acting at once) does not; the look-ahead is the state at
    t + d, and its filtered part equals the no-look-ahead filter's."""
    n = 80
    states, u = delayed_run(n)
    aware = filter_run(DelayedInputEKF(PARAMS, V, TS, STEPS * TS, look_ahead=False), states, u)
    plain = filter_run(ExtendedKalmanFilter(PARAMS, V, TS), states, u)
    err_aware = np.abs(aware - states[:n]).max()
    err_plain = np.abs(plain - states[:n]).max()
    assert err_aware < 1e-6 < 1e-2 < err_plain
    ahead = filter_run(DelayedInputEKF(PARAMS, V, TS, STEPS * TS), states, u)
    np.testing.assert_allclose(ahead[: n - STEPS], states[STEPS:n], rtol=0, atol=1e-6)


def test_delay_compensated_law_acts_for_the_instant_the_command_lands():
    from dipcontrol.control.time_varying import OpenLoop

    law = OpenLoop(force=lambda t: 10.0 * t, x_ref=np.zeros(6), name="ramp")
    est = DelayedInputEKF(PARAMS, V, TS, 0.0201)  # rounds to 4 samples
    assert est.delay == pytest.approx(0.02, abs=1e-15)
    comp = DelayCompensated(law, est)
    assert comp(1.0, np.zeros(6)) == pytest.approx(10.0 * 1.02)
    assert comp.describe()["estimator"]["delay"] == pytest.approx(0.02)
    with pytest.raises(DesignError, match="look_ahead"):
        DelayCompensated(law, DelayedInputEKF(PARAMS, V, TS, 0.02, look_ahead=False))
    with pytest.raises(DesignError, match="delay must be"):
        DelayedInputEKF(PARAMS, V, TS, -0.01)
