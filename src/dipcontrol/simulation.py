"""Closed-loop simulation of the nonlinear plant or a linear model, with honest failure modes.

``simulate`` integrates ``dx/dt = f(x, sat(controller(t, x)))`` with SciPy's ``solve_ivp``
(DOP853, tight tolerances, terminal events) or, for comparison, fixed-step RK4 or the course
report's explicit Euler. A fall is a result: the run stops when an angle leaves
``|theta_i| <= fall_angle``, the cart leaves ``|x| <= x_max`` or the state stops being finite,
and the :class:`Trajectory` says so in ``status``. Cost integrals (``effort = int u^2 dt``,
``itse = int t e'We dt``, ``quadratic = int e'Qe + R u^2 dt``) are integrated as extra ODE
states, so they are as accurate as the trajectory.

A sampled controller (``controller.sample_time``) is applied with a zero-order hold: the force is
computed at each sample and held until the next, the plant integrated in between.

Explicit Euler (the course report's scheme) is for comparison only. It pumps energy into the
passive plant: hanging near down-down (theta = 3 rad) for 10 s, the total energy grows by 0.42 %
at dt = 1 ms and by 50 % at dt = 10 ms (RK4: 1e-13 and 1e-8). In closed loop its error hides
behind the force held over each step: with the ``report`` LQR from the paper's initial state the
final state after 10 s is off by 2.2e-5 at 1 ms and 1.1e-4 at 5 ms (RK4: 5.0e-6 and 2.6e-5),
against DOP853 with the continuous law (``tests/test_simulation.py::test_euler_drifts``).
"""

from __future__ import annotations

import io
import numbers
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.integrate import solve_ivp

from dipcontrol.errors import DipcontrolError
from dipcontrol.linear import LinearModel
from dipcontrol.model import DoublePendulumCart
from dipcontrol.serialization import dumps

if TYPE_CHECKING:
    from dipcontrol.sim.effects import RigEffects

STATUSES = ("stabilized", "not_settled", "fell", "left_track", "diverged")

#: A run is "stabilized" when, over its last SETTLE_WINDOW seconds, the cart is within
#: SETTLE_CART_TOL (m) of its set-point and both angles within SETTLE_ANGLE_TOL (rad) of upright.
SETTLE_WINDOW = 0.5
SETTLE_CART_TOL = 0.01
SETTLE_ANGLE_TOL = np.deg2rad(0.5)

#: e^2 of the paper's eq. (30): cart error, theta1 and theta2 (rad) with unit weights.
PAPER_ERROR_WEIGHT = np.array([1.0, 0.0, 1.0, 0.0, 1.0, 0.0])

#: Any state entry beyond this magnitude (m, m/s, rad, rad/s) ends the run as "diverged".
DIVERGED = 1e4

Plant = DoublePendulumCart | LinearModel
Controller = Callable[[float, np.ndarray], Any]


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A simulated run (SI units).

    Attributes
    ----------
    t : (n,) s;  x : (n, 6) states;  u : (n,) applied (saturated) force, N
    y : (n, 3) outputs [x, theta1, theta2]
    status : one of STATUSES;  message : why the run ended
    t_event : time of the fall / track exit / divergence (NaN if none)
    integrals : ``effort``, ``itse``, ``quadratic`` up to the end of the run
    inputs : what produced it (plant, controller, x0, x_ref, limits, method)
    x_est : (n, 6) the controller's state estimate (output feedback / noisy rigs), else None
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    status: str
    message: str
    t_event: float
    integrals: dict[str, float]
    inputs: dict[str, Any] = field(default_factory=dict)
    x_est: np.ndarray | None = None

    @property
    def y(self) -> np.ndarray:
        return self.x[:, [0, 2, 4]]

    @property
    def x_ref(self) -> np.ndarray:
        return np.asarray(self.inputs.get("x_ref", np.zeros(6)), dtype=float)

    COLUMNS = ("t", "x", "xdot", "theta1", "theta1dot", "theta2", "theta2dot", "u")

    def table(self) -> np.ndarray:
        """(n, 8) array of the COLUMNS."""
        return np.column_stack([self.t, self.x, self.u])

    def to_csv(self, path: str | None = None) -> str:
        """CSV text with a header row (also written to ``path`` if given)."""
        buf = io.StringIO()
        np.savetxt(buf, self.table(), delimiter=",", header=",".join(self.COLUMNS),
                   comments="", fmt="%.10g")
        text = buf.getvalue()
        if path is not None:
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(text)
        return text

    def to_json(self) -> str:
        """JSON text of the whole trajectory (NaN as null)."""
        return dumps({"status": self.status, "message": self.message, "t_event": self.t_event,
                      "integrals": self.integrals, "inputs": self.inputs, "t": self.t, "x": self.x,
                      "u": self.u}, indent=None)

    def to_pandas(self):
        """A pandas DataFrame of the COLUMNS indexed by nothing (needs pandas)."""
        try:
            import pandas as pd
        except ModuleNotFoundError:
            raise DipcontrolError("pandas is not installed: pip install 'dipcontrol[pandas]'") from None
        return pd.DataFrame(self.table(), columns=list(self.COLUMNS))

    def plot(self, **kwargs: Any):
        """Matplotlib figure of x, theta1, theta2 with set-point, band and settling time (viz.plot_states)."""
        from dipcontrol.viz import plot_states

        return plot_states(self, **kwargs)


def _vector(name: str, value: Any) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.shape != (6,):
        raise DipcontrolError(f"{name} must have 6 entries [x, xdot, theta1, theta1dot, theta2, "
                              f"theta2dot], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DipcontrolError(f"{name} contains NaN or inf")
    return arr


def _positive(name: str, value: float | None, allow_none: bool = True) -> float | None:
    if value is None and allow_none:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) \
            or not np.isfinite(value) or value <= 0:
        raise DipcontrolError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def _weights(Q: Any, R: Any, W: Any) -> tuple[np.ndarray, float, np.ndarray]:
    """Cost weights: Q (6, 6) or its diagonal (6,), R a number > 0, W the ITSE diagonal (6,)."""
    try:
        Qm = np.array(Q, dtype=float)
        Qm = np.diag(Qm) if Qm.shape == (6,) else Qm
        Rv = np.array(R, dtype=float).reshape(-1)
        Wv = np.array(W, dtype=float)
    except (TypeError, ValueError):
        raise DipcontrolError("cost weights must be numbers: Q (6x6 or 6), R (1), W (6)") from None
    if Qm.shape != (6, 6) or not np.all(np.isfinite(Qm)):
        raise DipcontrolError(f"cost weight Q must be a finite 6x6 matrix or 6 diagonal entries, "
                              f"got shape {Qm.shape}")
    if Rv.shape != (1,) or not np.isfinite(Rv[0]):
        raise DipcontrolError(f"cost weight R must be one finite number, got {R!r}")
    if Wv.shape != (6,) or not np.all(np.isfinite(Wv)) or np.any(Wv < 0):
        raise DipcontrolError(f"error_weight must be 6 finite numbers >= 0 (the ITSE diagonal), "
                              f"got {W!r}")
    return Qm, float(Rv[0]), Wv


def simulate(plant: Plant, controller: Controller, x0: Any, t_final: float,
             x_ref: Any = None, u_max: float | None = None, x_max: float | None = None,
             dt_out: float = 0.01, method: str = "dop853", dt: float = 1e-3,
             rtol: float = 1e-9, atol: float = 1e-11, fall_angle: float | None = np.pi / 2,
             cost_weights: tuple[Any, Any] | None = None, max_wall_time: float = 20.0,
             error_weight: Any = PAPER_ERROR_WEIGHT, effects: RigEffects | None = None) -> Trajectory:
    """Simulate the closed loop from ``x0`` for ``t_final`` seconds.

    Parameters
    ----------
    plant : DoublePendulumCart (nonlinear) or LinearModel (same call)
    controller : callable ``u = controller(t, x)``; with ``x_ref`` given it must offer
        ``with_setpoint`` (as StateFeedback does)
    x0 : (6,) initial state;  x_ref : (6,) set-point (default: the controller's)
    u_max : force limit |u| <= u_max (N);  x_max : track half-length |x| <= x_max (m)
    dt_out : output sample period (s);  method : "dop853" | "rk4" | "euler"
    dt : step of the fixed-step methods (s);  rtol, atol : tolerances of DOP853
    fall_angle : |theta_i| beyond which the run "fell" (rad); None disables
    cost_weights : (Q, R) of the quadratic cost (default the controller's, else I and 1)
    max_wall_time : wall-clock budget (s); a run that exceeds it ends as "diverged"
    error_weight : (6,) diagonal of W in the ITSE term (default the paper's e^2)
    effects : non-ideal effects of a real rig (sampling, noise, quantisation, delay, actuator
        lag); when active the run goes through :func:`dipcontrol.rig.simulate_rig`
    """
    if (effects is not None and effects.active) or controller.estimator is not None:
        from dipcontrol.rig import RigEffects, simulate_rig

        if method != "dop853":
            raise DipcontrolError(f"method {method!r} does not apply to the rig loop (always RK4 "
                                  "sub-steps of dt between samples); leave method at its default")

        return simulate_rig(plant, controller, x0, t_final, effects or RigEffects(), x_ref=x_ref,
                            u_max=u_max,
                            x_max=x_max, dt_out=dt_out, dt=dt, fall_angle=fall_angle,
                            cost_weights=cost_weights, max_wall_time=max_wall_time,
                            error_weight=error_weight)
    setup = prepare(plant, controller, x0, t_final, x_ref, u_max, x_max, dt_out, fall_angle,
                    cost_weights, max_wall_time, error_weight)
    if method not in ("dop853", "rk4", "euler"):
        raise DipcontrolError(f"unknown method {method!r}; use dop853, rk4 or euler")
    controller, force = setup.controller, setup.force
    sample_time = getattr(controller, "sample_time", None)
    runner = _run_adaptive if method == "dop853" else _run_fixed
    holds: list[tuple[float, float]] = []  # (time, force) of every zero-order-hold update
    ts, zs, status, message, t_event = runner(
        setup.rhs, force, np.concatenate([setup.x0, np.zeros(3)]), setup.t_final, setup.dt_out,
        sample_time, setup.events, method=method, dt=dt, rtol=rtol, atol=atol, holds=holds)
    xs = zs[:, :6]
    if sample_time is not None or method != "dop853":
        # the force actually held at each output time (the latest update at or before it)
        t_hold, u_hold = np.array(holds).T
        us = u_hold[np.clip(np.searchsorted(t_hold, ts + 1e-12, side="right") - 1, 0, None)]
    else:
        us = np.array([force(t, x) if np.all(np.isfinite(x)) else np.nan for t, x in zip(ts, xs)])
    return setup.finish(ts, zs, us, status, message, t_event,
                        method=method, dt=dt if method != "dop853" else None, rtol=rtol, atol=atol)


@dataclass(eq=False)
class Setup:
    """Validated inputs of a run and the pieces every integrator shares (internal)."""

    plant: Plant
    controller: Controller
    x0: np.ndarray
    t_final: float
    dt_out: float
    u_max: float | None
    x_max: float | None
    ref: np.ndarray
    Q: np.ndarray
    R: float
    W: np.ndarray
    fall_angle: float | None
    deadline: float
    events: _Events = field(init=False)

    def __post_init__(self) -> None:
        self.events = _Events(self.fall_angle, self.x_max)

    def saturate(self, u: float) -> float:
        return u if self.u_max is None else min(max(u, -self.u_max), self.u_max)

    def force(self, t: float, x: np.ndarray) -> float:
        """The saturated control force for the (true or estimated) state x."""
        return self.saturate(float(np.asarray(self.controller(t, x)).reshape(-1)[0]))

    def rhs(self, t: float, z: np.ndarray, u: float) -> np.ndarray:
        """d/dt of [x (6), int u^2, int t e'We, int e'Qe + R u^2] for a held force u."""
        if time.monotonic() > self.deadline:
            raise _OutOfTime
        x = z[:6]
        e = x - self.ref
        out = np.empty(9)
        out[:6] = self.plant.dynamics(x, u)
        out[6] = u * u
        out[7] = t * (e * self.W) @ e
        out[8] = e @ self.Q @ e + self.R * u * u
        return out

    def finish(self, ts: np.ndarray, zs: np.ndarray, us: np.ndarray, status: str | None,
               message: str | None, t_event: float, x_est: np.ndarray | None = None,
               **inputs: Any) -> Trajectory:
        """Assemble the Trajectory (final status, integrals, inputs)."""
        xs = zs[:, :6]
        if status is None:
            status, message = _final_status(ts, xs, self.ref, self.t_final)
        last = zs[-1, 6:9] if np.all(np.isfinite(zs[-1, 6:9])) else np.full(3, np.nan)
        ctrl = self.controller
        record = {
            "plant": "linear" if isinstance(self.plant, LinearModel) else "nonlinear",
            "params": self.plant.params.to_dict() if self.plant.params is not None else None,
            "controller": ctrl.describe() if hasattr(ctrl, "describe") else repr(ctrl),
            "x0": self.x0, "x_ref": self.ref, "t_final": self.t_final, "u_max": self.u_max,
            "x_max": self.x_max, "fall_angle": self.fall_angle, "dt_out": self.dt_out, **inputs,
        }
        return Trajectory(t=ts, x=xs, u=us, status=status, message=message, t_event=t_event,
                          integrals={"effort": float(last[0]), "itse": float(last[1]),
                                     "quadratic": float(last[2]), "R": self.R},
                          inputs=record, x_est=x_est)


def prepare(plant: Plant, controller: Controller, x0: Any, t_final: float, x_ref: Any,
            u_max: float | None, x_max: float | None, dt_out: float,
            fall_angle: float | None, cost_weights: tuple[Any, Any] | None,
            max_wall_time: float, error_weight: Any) -> Setup:
    """Validate the common arguments of :func:`simulate` (one-line DipcontrolErrors)."""
    x0 = _vector("x0", x0)
    t_final = _positive("t_final", t_final, allow_none=False)
    dt_out = _positive("dt_out", dt_out, allow_none=False)
    u_max, x_max = _positive("u_max", u_max), _positive("x_max", x_max)
    if x_ref is not None:
        if not hasattr(controller, "with_setpoint"):
            raise DipcontrolError("this controller cannot take a set-point (no with_setpoint)")
        controller = controller.with_setpoint(_vector("x_ref", x_ref))
    ref = np.asarray(getattr(controller, "x_ref", np.zeros(6)), dtype=float)
    design = getattr(controller, "controller", controller)  # an LQG's state-feedback part
    Q, R = cost_weights if cost_weights is not None else (
        getattr(design, "Q", np.eye(6)), getattr(design, "R", 1.0))
    Q, R, W = _weights(Q, R, error_weight)
    return Setup(plant, controller, x0, t_final, dt_out, u_max, x_max, ref, Q, R, W, fall_angle,
                 time.monotonic() + _positive("max_wall_time", max_wall_time, allow_none=False))


class _OutOfTime(Exception):
    """Raised from the right-hand side when the wall-time budget is spent."""

    message = "the wall-time budget ran out (stiff or diverging run)"


@dataclass
class _Events:
    """Terminal conditions shared by both integrators."""

    fall_angle: float | None
    x_max: float | None

    def functions(self) -> list[Callable[[float, np.ndarray], float]]:
        fns = []
        if self.fall_angle is not None:
            fns += [lambda t, z: self.fall_angle - abs(z[2]), lambda t, z: self.fall_angle - abs(z[4])]
        if self.x_max is not None:
            fns.append(lambda t, z: self.x_max - abs(z[0]))
        fns.append(lambda t, z: 1.0 if np.all(np.isfinite(z)) and np.abs(z[:6]).max() < DIVERGED
                   else -1.0)
        for f in fns:
            f.terminal, f.direction = True, -1
        return fns

    def classify(self, z: np.ndarray) -> tuple[str, str]:
        if not np.all(np.isfinite(z)) or np.abs(z[:6]).max() >= DIVERGED * (1 - 1e-9):
            return "diverged", f"the state became non-finite or passed {DIVERGED:g} (SI units)"
        if self.fall_angle is not None and max(abs(z[2]), abs(z[4])) >= self.fall_angle * (1 - 1e-9):
            which = 1 if abs(z[2]) >= abs(z[4]) else 2
            return "fell", f"link {which} passed {np.rad2deg(self.fall_angle):.0f} deg from upright"
        return "left_track", f"the cart left the track |x| <= {self.x_max} m"


def _run_adaptive(rhs, force, z0, t_final, dt_out, sample_time, events, **kw):
    """DOP853 with terminal events, in chunks (controller samples, or about 1 s of time).

    Chunks keep a partial trajectory when the wall-time budget runs out mid-run.
    """
    grid = output_grid(t_final, dt_out)
    chunk = sample_time if sample_time is not None else max(dt_out, min(1.0, t_final / 10))
    bounds = np.append(np.arange(0.0, t_final - 1e-12 * t_final, chunk), t_final)
    segments = [(t0, t1, t0 if sample_time is not None else None)
                for t0, t1 in zip(bounds[:-1], bounds[1:])]
    fns = events.functions()
    ts, zs = [grid[:1]], [z0[None, :]]
    z = z0
    for t0, t1, t_hold in segments:
        if t_hold is None:
            def fun(t, zz):
                return rhs(t, zz, force(t, zz[:6]))
        else:
            u_hold = force(t_hold, z[:6])
            kw["holds"].append((t_hold, u_hold))

            def fun(t, zz, u_hold=u_hold):
                return rhs(t, zz, u_hold)
        inside = grid[(grid > t0) & (grid <= t1)]
        on_grid = len(inside) and inside[-1] == t1
        t_eval = inside if on_grid else np.append(inside, t1)  # t1 for the next segment's start
        try:
            with np.errstate(all="ignore"):
                sol = solve_ivp(fun, (t0, t1), z, method="DOP853", rtol=kw["rtol"],
                                atol=kw["atol"], events=fns, t_eval=t_eval)
        except _OutOfTime:
            return *_stack(ts, zs), "diverged", _OutOfTime.message, t0
        except (ValueError, ArithmeticError) as exc:
            return *_stack(ts, zs), "diverged", f"integration failed: {exc}", t0
        t_out = np.asarray(sol.t, dtype=float)
        z_out = np.asarray(sol.y, dtype=float).reshape(len(z), -1).T  # [] when no output
        keep = np.isin(t_out, inside)
        ts.append(t_out[keep])
        zs.append(z_out[keep])
        if sol.status == 1:  # a terminal event
            te = next(e[0] for e in sol.t_events if len(e))
            ze = next(e[0] for e in sol.y_events if len(e))
            ts.append(np.array([te]))
            zs.append(ze[None, :])
            status, message = events.classify(ze)
            return *_stack(ts, zs), status, message, float(te)
        if sol.status < 0:
            return *_stack(ts, zs), "diverged", f"integration failed: {sol.message}", t0
        z = z_out[-1]
    return *_stack(ts, zs), None, None, float("nan")


def output_grid(t_final: float, dt_out: float) -> np.ndarray:
    """Output times 0, dt_out, 2 dt_out, ... and always t_final itself (s)."""
    grid = np.arange(0.0, t_final, dt_out)
    return np.append(grid[grid < t_final * (1 - 1e-12)], t_final)


def _stack(ts, zs):
    return np.concatenate(ts), np.concatenate(zs)


def _run_fixed(rhs, force, z0, t_final, dt_out, sample_time, events, **kw):
    """Fixed-step RK4 or explicit Euler, force held over each step (or controller sample)."""
    dt = _positive("dt", kw["dt"], allow_none=False)
    n_steps = int(np.ceil(t_final / dt - 1e-9))
    every = max(1, int(round(dt_out / dt)))
    hold_every = None if sample_time is None else max(1, round(sample_time / dt))
    if hold_every is not None and abs(hold_every * dt - sample_time) > 1e-9 * sample_time:
        raise DipcontrolError(f"the controller period {sample_time} s is not a multiple of the "
                              f"step dt = {dt} s; choose dt = {sample_time} / N")
    fns = events.functions()
    ts, zs = [0.0], [z0]
    z = z0.copy()
    u = 0.0
    try:
        for k in range(n_steps):
            t = k * dt
            h = min(dt, t_final - t)
            if hold_every is None or k % hold_every == 0:
                u = force(t, z[:6])
                kw["holds"].append((t, u))
            if kw["method"] == "euler":
                z = z + h * rhs(t, z, u)
            else:
                k1 = rhs(t, z, u)
                k2 = rhs(t + h / 2, z + h / 2 * k1, u)
                k3 = rhs(t + h / 2, z + h / 2 * k2, u)
                k4 = rhs(t + h, z + h * k3, u)
                z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if any(f(t + h, z) < 0 for f in fns):
                ts.append(t + h)
                zs.append(z)
                status, message = events.classify(z)
                return np.array(ts), np.array(zs), status, message, t + h
            if (k + 1) % every == 0 or k == n_steps - 1:
                ts.append(t + h)
                zs.append(z.copy())
    except _OutOfTime:
        return np.array(ts), np.array(zs), "diverged", _OutOfTime.message, ts[-1]
    return np.array(ts), np.array(zs), None, None, float("nan")


def _final_status(ts: np.ndarray, xs: np.ndarray, ref: np.ndarray, t_final: float) -> tuple[str, str]:
    span = min(SETTLE_WINDOW, 0.5 * t_final)
    window = ts >= ts[-1] - span
    err = xs[window] - ref
    cart = np.abs(err[:, 0]).max()
    angle = np.abs(err[:, [2, 4]]).max()
    if cart <= SETTLE_CART_TOL and angle <= SETTLE_ANGLE_TOL:
        return "stabilized", (f"within {SETTLE_CART_TOL * 100:g} cm and "
                              f"{np.rad2deg(SETTLE_ANGLE_TOL):g} deg of the set-point at the end")
    return "not_settled", (f"still {cart * 100:.2g} cm / {np.rad2deg(angle):.2g} deg from the "
                           f"set-point over the last {span:g} s")
