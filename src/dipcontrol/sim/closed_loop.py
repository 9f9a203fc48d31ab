"""One closed loop: validated inputs, right-hand side, terminal events and the record.

:class:`ClosedLoop` is what both paths of :func:`dipcontrol.simulate` share: the continuous
reference path (:mod:`.continuous`, DOP853) and the fixed-step loop (:mod:`.sampled`). It holds
the validated inputs of a run, integrates ``dx/dt = f(x, u)`` together with the cost integrals
(``effort = int u^2 dt``, ``itse = int t e'We dt``, ``quadratic = int e'Qe + R u^2 dt``,
``e = x - x_ref``) as extra states, stops on a fall, a track exit, divergence or the wall-time
budget, and assembles the :class:`~.trajectory.Trajectory`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from dipcontrol import validation as check
from dipcontrol.control.contract import Controller
from dipcontrol.errors import ConfigError
from dipcontrol.model.chain import CartPendulum
from dipcontrol.model.linear import LinearModel
from dipcontrol.sim.outcome import DIVERGENCE_LIMIT, classify, final_status
from dipcontrol.sim.trajectory import Trajectory, output_grid

PAPER_ERROR_WEIGHT = np.array([1.0, 0.0, 1.0, 0.0, 1.0, 0.0])
"""e^2 of the paper's eq. (30): cart error, theta1 and theta2 (rad) with unit weights (the
diagonal of W in ``itse = int t e' W e dt``)."""
PAPER_ERROR_WEIGHT.setflags(write=False)


def paper_error_weight(n_states: int = 6) -> np.ndarray:
    """The paper's e^2 for 2 N + 2 states: 1 on the cart and on every angle, 0 on the rates."""
    w = np.zeros(n_states)
    w[0::2] = 1.0
    return w


MAX_OUTPUT_SAMPLES = 50_000_000
"""Output samples one run may record (a (n, 2N+2) float array each, plus the force)."""

Plant = CartPendulum | LinearModel
"""What a closed loop simulates: the nonlinear plant (any N; the double is a
:class:`~dipcontrol.model.plant.DoublePendulumCart`) or a linear model."""


class WallTimeError(Exception):
    """Raised from the right-hand side when the run's wall-time budget is spent."""

    message = "the wall-time budget ran out (stiff or diverging run)"


def _cost_weights(Q: Any, R: Any, W: Any, n: int = 6) -> tuple[np.ndarray, float, np.ndarray]:
    """Cost weights: Q (n, n) or its diagonal (n,), R a number, W the ITSE diagonal (n,) >= 0."""
    try:
        Qm = np.array(Q, dtype=float)
        Qm = np.diag(Qm) if Qm.shape == (n,) else Qm
        Rv = np.array(R, dtype=float).reshape(-1)
        Wv = np.array(W, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"cost weights must be numbers: Q ({n}x{n} or {n}), R (1), W ({n})") from None
    if Qm.shape != (n, n) or not np.all(np.isfinite(Qm)):
        raise ConfigError(
            f"cost weight Q must be a finite {n}x{n} matrix or {n} diagonal entries, got shape {Qm.shape}"
        )
    if Rv.shape != (1,) or not np.isfinite(Rv[0]):
        raise ConfigError(f"cost weight R must be one finite number, got {R!r}")
    if Wv.shape != (n,) or not np.all(np.isfinite(Wv)) or np.any(Wv < 0):
        raise ConfigError(f"error_weight must be {n} finite numbers >= 0 (the ITSE diagonal), got {W!r}")
    return Qm, float(Rv[0]), Wv


@dataclass(eq=False)
class ClosedLoop:
    """The validated inputs of one run and what every integrator of it shares (SI units).

    Build it with :meth:`build` (which validates); attributes: ``plant``, ``controller`` (the
    contract's, set-point applied), ``x0`` (n,), ``t_final``, ``dt_out`` (s), ``u_max`` (N) and
    ``x_max`` (m) or None, ``ref`` (n,) the set-point, cost weights ``Q`` (n, n), ``R``, ``W``
    (n,), ``fall_angle`` (rad) or None, ``deadline`` (time.monotonic() value); n = 2 N + 2 is the
    plant's number of states (``n_states``).
    """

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

    @classmethod
    def build(
        cls,
        plant: Plant,
        controller: Controller,
        x0: Any,
        t_final: float,
        x_ref: Any = None,
        u_max: float | None = None,
        x_max: float | None = None,
        dt_out: float = 0.01,
        fall_angle: float | None = np.pi / 2,
        cost_weights: tuple[Any, Any] | None = None,
        max_wall_time: float = 20.0,
        error_weight: Any = None,
    ) -> ClosedLoop:
        """Validate the arguments of :func:`dipcontrol.simulate` (one-line ConfigErrors).

        ``error_weight`` None is :func:`paper_error_weight` of the plant's states.
        """
        n = plant.n_states
        x0 = check.state("x0", x0, n)
        t_final = check.positive("t_final", t_final, unit="s")
        dt_out = check.positive("dt_out", dt_out, unit="s")
        samples = t_final / dt_out
        if samples > MAX_OUTPUT_SAMPLES:
            raise ConfigError(
                f"t_final / dt_out = {samples:.3g} output samples is more than the "
                f"{MAX_OUTPUT_SAMPLES:.0e} one run records; choose a larger output "
                "period dt_out or a shorter t_final"
            )
        check.check_memory(
            samples * 8 * (n + 8),
            "the recorded trajectory",
            "choose a larger output period dt_out or a shorter t_final",
        )
        u_max = check.positive("u_max", u_max, allow_none=True, unit="N")
        x_max = check.positive("x_max", x_max, allow_none=True, unit="m")
        fall_angle = check.positive("fall_angle", fall_angle, allow_none=True, unit="rad")
        if x_ref is not None:
            controller = controller.with_setpoint(check.state("x_ref", x_ref, n))
        ref = np.array(controller.x_ref, dtype=float)
        if ref.shape != (n,):
            raise ConfigError(
                f"controller {controller.name} drives to a set-point of {ref.size} entries but the plant "
                f"has {n} states; design it on this plant, or give x_ref ({n} numbers)"
            )
        weights = cost_weights if cost_weights is not None else controller.weights
        Q, R = weights if weights is not None else (np.eye(n), 1.0)
        W = paper_error_weight(n) if error_weight is None else error_weight
        Q, R, W = _cost_weights(Q, R, W, n)
        budget = check.positive("max_wall_time", max_wall_time, unit="s")
        return cls(
            plant,
            controller,
            x0,
            t_final,
            dt_out,
            u_max,
            x_max,
            ref,
            Q,
            R,
            W,
            fall_angle,
            time.monotonic() + budget,
        )

    def output_grid(self) -> np.ndarray:
        """Output times (s): every ``dt_out`` from 0, and ``t_final``."""
        return output_grid(self.t_final, self.dt_out)

    def saturate(self, u: float) -> float:
        """``u`` clipped to ``|u| <= u_max`` (N)."""
        return u if self.u_max is None else min(max(u, -self.u_max), self.u_max)

    def force(self, t: float, x: np.ndarray) -> float:
        """The saturated force (N) of the controller for the state (or estimate) x at t (s)."""
        return self.saturate(float(np.asarray(self.controller(t, x)).reshape(-1)[0]))

    @property
    def n_states(self) -> int:
        """Number of plant states n = 2 N + 2 (the integrals follow them in ``z``)."""
        return self.x0.shape[0]

    def rhs(self, t: float, z: np.ndarray, u: float, push: np.ndarray | None = None) -> np.ndarray:
        """d/dt of ``[x (n), int u^2, int t e'We, int e'Qe + R u^2]`` for an applied force u (N).

        ``push`` (N+1,): a cart force (N) added to ``u`` (not to the integrals) and link torques
        (N m) on the absolute angles, added by superposition, ``qdd += M(q)^-1 [0, tau]``.
        """
        if time.monotonic() > self.deadline:
            raise WallTimeError
        n = self.n_states
        x = z[:n]
        e = x - self.ref
        out = np.empty(n + 3)
        if push is None:
            out[:n] = self.plant.dynamics(x, u)
        else:
            out[:n] = self.plant.dynamics(x, u + push[0])
            if push[1:].any():
                out[1:n:2] += np.linalg.solve(self.plant.mass_matrix(x[0::2]), [0.0, *push[1:]])
        out[n] = u * u
        out[n + 1] = t * (e * self.W) @ e
        out[n + 2] = e @ self.Q @ e + self.R * u * u
        return out

    def event_functions(self) -> list[Callable[[float, np.ndarray], float]]:
        """Terminal events (a fall, a track exit, divergence), negative once they happened."""
        fns = []
        n = self.n_states
        if self.fall_angle is not None:
            fall = self.fall_angle
            fns += [lambda t, z, i=i: fall - abs(z[i]) for i in range(2, n, 2)]  # one per link
        if self.x_max is not None:
            x_max = self.x_max
            fns.append(lambda t, z: x_max - abs(z[0]))
        fns.append(
            lambda t, z: 1.0 if np.all(np.isfinite(z)) and np.abs(z[:n]).max() < DIVERGENCE_LIMIT else -1.0
        )
        for f in fns:
            f.terminal, f.direction = True, -1
        return fns

    def classify(self, z: np.ndarray) -> tuple[str, str]:
        """Status and message of a run stopped by an event at z (state and integrals,
        :func:`~.outcome.classify` of the state)."""
        failure = classify(z[: self.n_states], self.fall_angle, self.x_max)
        # an event fires only past an edge, so classify finds it; the track is the one left
        return failure or ("left_track", f"the cart left the track |x| <= {self.x_max} m")

    def finish(
        self,
        ts: ArrayLike,
        zs: ArrayLike,
        us: ArrayLike,
        status: str | None,
        message: str | None,
        t_event: float,
        x_est: np.ndarray | None = None,
        **inputs: Any,
    ) -> Trajectory:
        """Assemble the Trajectory: final status (when no event ended it), integrals, inputs.

        ``ts`` (k,) s, ``zs`` (k, n + 3) states and integrals, ``us`` (k,) N: arrays or lists of rows.
        """
        ts, zs, us = np.asarray(ts, dtype=float), np.asarray(zs, dtype=float), np.asarray(us, dtype=float)
        n = self.n_states
        xs = zs[:, :n]
        if status is None:
            status, message = final_status(ts, xs, self.ref, self.t_final)
        last = zs[-1, n : n + 3] if np.all(np.isfinite(zs[-1, n : n + 3])) else np.full(3, np.nan)
        record = {
            "plant": "linear" if isinstance(self.plant, LinearModel) else "nonlinear",
            "params": self.plant.params.to_dict() if self.plant.params is not None else None,
            "controller": self.controller.describe(),
            "x0": self.x0,
            "x_ref": self.ref,
            "t_final": self.t_final,
            "u_max": self.u_max,
            "x_max": self.x_max,
            "fall_angle": self.fall_angle,
            "dt_out": self.dt_out,
            **inputs,
        }
        return Trajectory(
            t=ts,
            x=xs,
            u=us,
            status=status,
            message=message,
            t_event=t_event,
            integrals={
                "effort": float(last[0]),
                "itse": float(last[1]),
                "quadratic": float(last[2]),
                "R": self.R,
            },
            inputs=record,
            x_est=x_est,
        )
