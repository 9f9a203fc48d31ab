"""The fixed-step loop: RK4 or Euler, sampled control, a real rig's effects and output feedback.

One loop serves every fixed-step run of :func:`dipcontrol.simulate`: plain RK4 or Euler with
the controller updated every step, a sampled controller, the rig effects of
:class:`~dipcontrol.sim.rig.RigEffects` and LQG. (The batch kernel, the Gymnasium environment
and the MuJoCo engine have loops of their own.) It runs at the controller period ``Ts`` (the
rig's ``sample_time``, else the controller's, else the step ``dt``); between samples the plant
is integrated with ``n_sub = ceil(Ts / dt)`` steps of ``h = Ts / n_sub`` by
:func:`~dipcontrol.model.integration.rk4_step` (or Euler), the force held or, with an actuator
lag, the applied force ``f`` following ``tau df/dt = u_cmd - f`` as an extra state. The last
step is shortened to end at ``t_final`` exactly.

What the controller sees at sample k (time ``k Ts``):

- the measurement ``y = [x, theta1, ..., thetaN] + noise`` (seeded Gaussian, ``noise_std``), rounded
  to the encoder resolution (``counts_per_rev`` for the angles, ``cart_resolution`` for the cart);
- an output-feedback controller (``estimator`` not None, an LQG) gets the estimate: a discrete
  Kalman filter (period Ts) updates on ``y``, a continuous one integrates ``estimator_rhs`` as
  extra states with ``y`` held; either starts from the true initial state and is told the
  saturated command (not the delayed or lagged force, which it does not model); a
  state-feedback controller gets the true state when there are no sensor effects, otherwise the
  measured positions with velocities from backward differences ``(y_k - y_{k-1}) / Ts``,
  low-passed with ``velocity_tau`` (:func:`~dipcontrol.sim.rig.velocity_estimate`, what a rig
  without an observer does; 0 at the first sample);
- its command, plus the sample's force noise, through the response law, saturated, is applied
  ``delay`` seconds later (rounded to a whole number of steps); the pushes on at the sample are
  held until the next one (the batch kernel's conventions, ``docs/design/batch-kernel.md``).

Explicit Euler (the course report's scheme) is for comparison only: it pumps energy into the
passive plant (measured in ``docs/design/simulation.md``).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from dipcontrol import validation as check
from dipcontrol.errors import ConfigError
from dipcontrol.model.integration import rk4_step
from dipcontrol.sim.closed_loop import ClosedLoop, WallTimeError
from dipcontrol.sim.rig import RigEffects, force_noise_draw, velocity_estimate
from dipcontrol.sim.trajectory import Trajectory

METHODS = ("rk4", "euler")
"""The fixed-step schemes of :func:`run_sampled`."""


def run_sampled(loop: ClosedLoop, effects: RigEffects, dt: float = 1e-3, method: str = "rk4") -> Trajectory:
    """Run ``loop`` with fixed steps of at most ``dt`` under ``effects`` (see the module docstring).

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop to run (plant, controller, initial state, horizon, limits).
    effects : RigEffects
        The rig's effects (sample time, noise, quantisation, delay, actuator lag).
    dt : float, optional
        Largest integration step (s), > 0; default 1e-3.
    method : {"rk4", "euler"}, optional
        The fixed-step scheme; default ``"rk4"``.

    Returns
    -------
    Trajectory
        The run.

    Raises
    ------
    ConfigError
        On an unknown method, a bad ``dt``, or a controller designed for another period than the
        loop's.
    """
    if method not in METHODS:
        raise ConfigError(f"unknown fixed-step method {method!r}; use {' or '.join(METHODS)}")
    dt = check.positive("dt", dt, unit="s")
    ctrl = loop.controller
    # a filter with memory (an extended Kalman filter's covariance) runs as a fresh copy per run
    estimator = None if ctrl.estimator is None else ctrl.estimator.start()
    own = ctrl.sample_time
    Ts = effects.sample_time or own or dt
    if own is not None and estimator is None and abs(own - Ts) > 1e-12 * Ts:
        raise ConfigError(
            f"the controller was designed for a {own} s period but the loop samples "
            f"at {Ts} s; use the same sample time"
        )
    continuous_estimator = estimator is not None and estimator.sample_time is None
    if estimator is not None and not continuous_estimator and abs(estimator.sample_time - Ts) > 1e-12 * Ts:
        raise ConfigError(
            f"the discrete Kalman filter runs at {estimator.sample_time} s but the "
            f"loop samples at {Ts} s; design it for the loop's sample time"
        )
    if effects.delay >= loop.t_final:
        raise ConfigError(f"delay {effects.delay} s is not shorter than the horizon {loop.t_final} s")
    n_sub = max(1, math.ceil(Ts / dt - 1e-9))
    h = Ts / n_sub
    n_steps = math.ceil(loop.t_final / h - 1e-9)
    check.check_steps(n_steps, "this run", "choose a larger step dt or a shorter t_final")
    every = max(1, round(loop.dt_out / h))
    delay_steps = round(effects.delay / h)
    tau = effects.actuator_tau
    rng = np.random.default_rng(effects.seed)
    euler = method == "euler"
    n_samples = (n_steps + n_sub - 1) // n_sub
    force_noise = (
        force_noise_draw(effects.seed, effects.force_noise_std, n_samples)
        if effects.force_noise_std
        else np.zeros(n_samples)
    )
    n_links = loop.n_states // 2 - 1
    push = np.zeros(n_links + 1) if effects.pushes else None
    if push is not None and not hasattr(loop.plant, "mass_matrix"):
        raise ConfigError("pushes act on the nonlinear plant (its mass matrix); not on a linear model")

    # s = [x (n), effort, itse, quadratic, applied force f (index n + 3), xhat (n) of a continuous filter]
    n = loop.n_states
    f_at = n + 3
    s = np.concatenate([loop.x0, np.zeros(4), loop.x0 if continuous_estimator else []])
    queue: deque[float] = deque([0.0] * delay_steps)  # commands in flight, one per step
    u_cmd = u_in = 0.0
    y = y_prev = None
    vel = np.zeros(n_links + 1)  # the velocity estimate of a state feedback
    x_hat = loop.x0.copy()  # an estimator starts from the true initial state (documented)
    x_pred = loop.x0.copy()

    def derivative(t: float, state: np.ndarray) -> np.ndarray:
        out = np.zeros_like(state)
        applied = state[f_at] if tau > 0 else u_in
        out[:f_at] = loop.rhs(t, state[:f_at], applied, push)
        if tau > 0:
            out[f_at] = (u_in - state[f_at]) / tau
        if continuous_estimator:  # the analogue observer, driven by held y and the command
            out[f_at + 1 :] = estimator.estimator_rhs(state[f_at + 1 :], u_cmd, y)
        return out

    ts: list[float] = []
    zs: list[np.ndarray] = []
    us: list[float] = []
    xe: list[np.ndarray] = []

    def record(t: float) -> None:
        ts.append(t)
        zs.append(s[:f_at].copy())
        us.append(float(s[f_at]) if tau > 0 else u_in)
        xe.append(s[f_at + 1 :].copy() if continuous_estimator else x_hat.copy())

    status = message = None
    t_event = float("nan")
    fns = loop.event_functions()
    t = 0.0
    try:
        for k in range(n_steps):
            t = k * h
            if k % n_sub == 0:  # a controller sample
                sample = k // n_sub
                y = effects.measure(s[:n], rng)
                if continuous_estimator:
                    x_hat = s[f_at + 1 :].copy()
                elif estimator is not None:
                    x_hat = estimator.update(x_pred, y)
                elif effects.measured:
                    if y_prev is not None:
                        vel = velocity_estimate(vel, y, y_prev, Ts, effects.velocity_tau)
                    x_hat = np.empty(n)
                    x_hat[0::2], x_hat[1::2] = y, vel
                else:
                    x_hat = s[:n]
                u_cmd = _command(loop, effects, t, x_hat, force_noise[sample], u_cmd)
                if estimator is not None and not continuous_estimator:
                    x_pred = estimator.predict(x_hat, u_cmd)
                if push is not None:
                    push = effects.pushes_at(t, n_links)
                y_prev = y
            queue.append(u_cmd)
            u_in = queue.popleft()
            if k % every == 0:  # u[i] is the force applied from t[i] on
                record(t)
            hk = min(h, loop.t_final - t)
            s = s + hk * derivative(t, s) if euler else rk4_step(derivative, t, s, hk)
            t += hk
            if any(fn(t, s[:f_at]) < 0 for fn in fns):
                status, message = loop.classify(s[:f_at])
                t_event = t
                break
        record(t)
    except WallTimeError:
        status, message, t_event = "diverged", WallTimeError.message, ts[-1] if ts else 0.0
        if not ts:
            record(0.0)
    keep_estimate = effects.active or estimator is not None
    inputs = {"method": method, "dt": h, "sample_time": Ts}
    if effects.active:
        inputs["rig"] = effects.to_dict()
    x_est = np.array(xe) if keep_estimate else None
    return loop.finish(ts, zs, us, status, message, t_event, x_est=x_est, **inputs)


def _command(
    loop: ClosedLoop, effects: RigEffects, t: float, x_hat: np.ndarray, noise: float, u_prev: float
) -> float:
    """The saturated command (N) at sample time t (s): the controller's, plus the force noise
    ``noise`` (N), through the response law from the last command ``u_prev`` (N)."""
    if not (effects.force_noise_std or effects.response != 1.0):
        return loop.force(t, x_hat)
    u = float(np.asarray(loop.controller(t, x_hat)).reshape(-1)[0]) + noise
    if effects.response != 1.0:
        u = u_prev + effects.response * (u - u_prev)
    return loop.saturate(u)
