"""A real rig's loop: sampled control, noisy quantised sensors, delay and actuator lag.

The simulator owns every non-ideal effect, so controllers stay pure (as in dfki's
double_pendulum). :class:`RigEffects` switches them on one by one; all are off by default.
The loop runs at the controller period ``Ts``; between samples the plant is integrated with
fixed-step RK4 (``n = ceil(Ts / dt)`` sub-steps), the force held or, with an actuator lag, the
applied force ``f`` following ``tau df/dt = u_cmd - f`` as an extra state.

What the controller sees at sample k (time ``k Ts``):

- the measurement ``y = [x, theta1, theta2] + noise`` (seeded Gaussian, ``noise_std``), rounded
  to the encoder resolution (``counts_per_rev`` for the angles, ``cart_resolution`` for the cart);
- an output-feedback controller (``controller.estimator``, an LQG) gets ``y`` itself: a discrete
  Kalman filter (period Ts) updates on it, a continuous one integrates ``estimator_rhs`` over the
  sub-steps with ``y`` held; either starts from the true initial state, and is told the
  saturated command (not the delayed or lagged force, which it does not model); a
  state-feedback controller gets the true state when there are no sensor effects, otherwise the
  measured positions with velocities from backward differences ``(y_k - y_{k-1}) / Ts`` (what a
  rig without an observer does);
- its command is applied ``delay`` seconds later (rounded to a whole number of sub-steps).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from dipcontrol.errors import ConfigError
from dipcontrol.sim.effects import RigEffects
from dipcontrol.simulation import PAPER_ERROR_WEIGHT, Plant, Trajectory, _OutOfTime, prepare


def simulate_rig(plant: Plant, controller: Any, x0: Any, t_final: float, effects: RigEffects,
                 x_ref: Any = None, u_max: float | None = None, x_max: float | None = None,
                 dt_out: float = 0.01, dt: float = 1e-3, fall_angle: float | None = np.pi / 2,
                 cost_weights: tuple[Any, Any] | None = None, max_wall_time: float = 20.0,
                 error_weight: Any = PAPER_ERROR_WEIGHT) -> Trajectory:
    """Simulate the sampled loop with ``effects`` (arguments as :func:`dipcontrol.simulate`)."""
    setup = prepare(plant, controller, x0, t_final, x_ref, u_max, x_max, dt_out, fall_angle,
                    cost_weights, max_wall_time, error_weight)
    ctrl = setup.controller
    own = getattr(ctrl, "sample_time", None)
    Ts = effects.sample_time or own or 1e-3
    if own is not None and ctrl.estimator is None and abs(own - Ts) > 1e-12 * Ts:
        raise ConfigError(f"the controller was designed for a {own} s period but the loop samples "
                          f"at {Ts} s; use the same sample time")
    if not (isinstance(dt, (int, float)) and dt > 0):
        raise ConfigError(f"dt must be > 0 s, got {dt!r}")
    if effects.delay >= setup.t_final:
        raise ConfigError(f"delay {effects.delay} s is not shorter than the horizon {setup.t_final} s")
    n_sub = max(1, math.ceil(Ts / dt - 1e-9))
    h = Ts / n_sub
    delay_steps = int(round(effects.delay / h))
    every = max(1, int(round(setup.dt_out / h)))
    estimator = getattr(ctrl, "estimator", None)
    continuous_estimator = estimator is not None and getattr(estimator, "sample_time", None) is None
    if estimator is not None and not continuous_estimator and \
            abs(estimator.sample_time - Ts) > 1e-12 * Ts:
        raise ConfigError(f"the discrete Kalman filter runs at {estimator.sample_time} s but the "
                          f"loop samples at {Ts} s; design it for the loop's sample time")
    rng = np.random.default_rng(effects.seed)
    tau = effects.actuator_tau

    n_steps = math.ceil(setup.t_final / h - 1e-9)
    queue: deque[float] = deque([0.0] * delay_steps)  # commands in flight, one per sub-step
    x = setup.x0.copy()
    z = np.concatenate([x, np.zeros(3)])
    f = 0.0  # force applied to the plant (after lag)
    u_cmd = 0.0
    y_prev = None
    x_hat = setup.x0.copy()  # an estimator starts from the true initial state (documented)
    x_pred = setup.x0.copy()
    ts: list[float] = []
    zs: list[np.ndarray] = []
    us: list[float] = []
    xe: list[np.ndarray] = []

    def record(t: float, applied: float) -> None:
        ts.append(t)
        zs.append(z.copy())
        us.append(applied)
        xe.append(x_hat.copy())

    status = message = None
    t_event = float("nan")
    fns = setup.events.functions()
    t = 0.0
    try:
        for k in range(n_steps):
            t = k * h
            if k % n_sub == 0:  # a controller sample
                y = effects.measure(z[:6], rng)
                if estimator is not None and not continuous_estimator:
                    x_hat = estimator.update(x_pred, y)
                    u_cmd = setup.saturate(float(ctrl(t, x_hat)))
                    x_pred = estimator.predict(x_hat, u_cmd)
                elif estimator is not None:
                    u_cmd = setup.saturate(float(ctrl(t, x_hat)))
                else:
                    x_hat = _measured_state(z[:6], y, y_prev, Ts) if effects.sensor_effects else z[:6]
                    u_cmd = setup.force(t, x_hat)
                y_prev = y
            queue.append(u_cmd)
            u_in = queue.popleft()
            if k % every == 0:  # u[i] is the force applied from t[i] on
                record(t, f if tau > 0 else u_in)
            hk = min(h, setup.t_final - t)  # the last step ends exactly at t_final
            z, f = _rk4(setup.rhs, t, z, hk, u_in, f, tau)
            if continuous_estimator:  # the analogue observer, driven by held y and the command
                x_hat = _rk4_linear(estimator.estimator_rhs, x_hat, hk, u_cmd, y)
            t += hk
            if any(fn(t, z) < 0 for fn in fns):
                status, message = setup.events.classify(z)
                t_event = t
                break
        record(t, f if tau > 0 else u_in)
    except _OutOfTime:
        status, message, t_event = "diverged", _OutOfTime.message, ts[-1] if ts else 0.0
        if not ts:
            record(0.0, 0.0)
    return setup.finish(np.array(ts), np.array(zs), np.array(us), status, message, t_event,
                        x_est=np.array(xe), method="rig-rk4", dt=h, rig=effects.to_dict(),
                        sample_time=Ts)


def _measured_state(x: np.ndarray, y: np.ndarray, y_prev: np.ndarray | None, Ts: float) -> np.ndarray:
    """Positions from the sensors, velocities by backward difference (0 at the first sample)."""
    out = np.empty(6)
    out[[0, 2, 4]] = y
    out[[1, 3, 5]] = 0.0 if y_prev is None else (y - y_prev) / Ts
    return out


def _rk4_linear(rhs, xhat: np.ndarray, h: float, u: float, y: np.ndarray) -> np.ndarray:
    """One RK4 step of a time-invariant estimator ``xhat' = rhs(xhat, u, y)`` with u, y held."""
    k1 = rhs(xhat, u, y)
    k2 = rhs(xhat + h / 2 * k1, u, y)
    k3 = rhs(xhat + h / 2 * k2, u, y)
    k4 = rhs(xhat + h * k3, u, y)
    return xhat + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _rk4(rhs, t: float, z: np.ndarray, h: float, u: float, f: float, tau: float):
    """One RK4 step of the plant (+ integrals) and, with tau > 0, of the actuator lag."""
    if tau == 0:
        k1 = rhs(t, z, u)
        k2 = rhs(t + h / 2, z + h / 2 * k1, u)
        k3 = rhs(t + h / 2, z + h / 2 * k2, u)
        k4 = rhs(t + h, z + h * k3, u)
        return z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), u

    def full(tt, zz, ff):
        return rhs(tt, zz, ff), (u - ff) / tau

    k1, l1 = full(t, z, f)
    k2, l2 = full(t + h / 2, z + h / 2 * k1, f + h / 2 * l1)
    k3, l3 = full(t + h / 2, z + h / 2 * k2, f + h / 2 * l2)
    k4, l4 = full(t + h, z + h * k3, f + h * l3)
    return z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), f + h / 6 * (l1 + 2 * l2 + 2 * l3 + l4)
