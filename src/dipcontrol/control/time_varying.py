"""Time-varying feedback ``u = u_ff(t) - K(t) (x - x_ref(t))`` and the open-loop force.

:class:`TimeVaryingFeedback` is the affine law of a tracked plan (swing-up + TVLQR); a constant
:class:`~dipcontrol.control.state_feedback.StateFeedback` is its one-knot case. :class:`OpenLoop`
applies a constant force or a schedule and ignores the state.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from dipcontrol import validation as check
from dipcontrol.control.contract import AffineLaw
from dipcontrol.control.state_feedback import StateFeedback
from dipcontrol.errors import DesignError
from dipcontrol.model.linear import LinearModel, sorted_eigenvalues


@dataclass(frozen=True, eq=False, init=False)
class TimeVaryingFeedback:
    """An affine feedback ``u = u_ff(t) - K(t) (x - x_ref(t))`` given as tables on a time grid.

    The form of a tracked plan (a swing-up and its TVLQR); a constant ``StateFeedback`` is the
    one-knot case (``from_state_feedback``). The batch kernel (:mod:`dipcontrol.sim.batch`)
    evaluates the same formula.

    Parameters
    ----------
    t : array_like, shape (m,)
        Strictly increasing, finite knot times (s), m >= 1.
    K : array_like, shape (m, 1, n) or (m, n)
        Gains, one per knot (N per state unit); n = 2 N + 2 states for N links (6 for the double).
    u_ff : array_like, shape (m,), or float
        Feed-forward forces, one per knot (N); a scalar is shared.
    x_ref : array_like, shape (m, n) or (n,)
        Reference states, one per knot; a single state is shared.
    sample_time : float, optional
        Controller period (s), applied with a zero-order hold; None (default) for a
        continuous-time law.
    name : str, optional
        A label, default ``"time-varying"``.

    Attributes
    ----------
    t : ndarray, shape (m,)
        The knot times (s), read-only.
    K : ndarray, shape (m, 1, n)
        The gains, read-only.
    u_ff : ndarray, shape (m,)
        The feed-forward forces (N), read-only.
    x_plan : ndarray, shape (m, n)
        The reference states, read-only.
    sample_time : float or None
        The controller period (s).
    name : str
        The label.

    Raises
    ------
    DesignError
        When a table is not finite, has the wrong shape, or ``t`` is not strictly increasing.

    Notes
    -----
    Between knots every table is interpolated linearly,
    ``v(t) = (1 - w) v[i] + w v[i + 1]`` with ``w = (t - t[i]) / (t[i + 1] - t[i])`` for
    ``t[i] <= t < t[i + 1]``; before ``t[0]`` and from ``t[-1]`` on the end values hold, so after
    the plan the law is the constant feedback of its last knot (the hand-off). ``x_ref`` (n,) and
    ``u_eq`` are the end values (the contract's set-point).
    """

    t: np.ndarray
    K: np.ndarray
    u_ff: np.ndarray
    x_plan: np.ndarray
    sample_time: float | None
    name: str

    estimator: ClassVar[None] = None

    def __init__(
        self,
        t: Any,
        K: Any,
        u_ff: Any,
        x_ref: Any,
        sample_time: float | None = None,
        name: str = "time-varying",
    ) -> None:
        tt = np.array(t, dtype=float).reshape(-1)
        m = tt.size
        if m < 1 or not np.all(np.isfinite(tt)) or np.any(np.diff(tt) <= 0):
            raise DesignError("t must be finite, strictly increasing knot times (at least one)")
        KK = np.array(K, dtype=float)
        n = KK.shape[-1] if KK.ndim else 0
        if KK.shape == (m, n):
            KK = KK[:, None, :]
        if n < 4 or n % 2 or KK.shape != (m, 1, n) or not np.all(np.isfinite(KK)):
            raise DesignError(
                f"K must be finite gains of shape ({m}, 1, n) or ({m}, n), one per knot, with n = 2 N + 2 "
                f"states, got {np.shape(K)}"
            )
        uu = np.array(u_ff, dtype=float).reshape(-1) if np.ndim(u_ff) else np.full(m, u_ff, float)
        if uu.shape != (m,) or not np.all(np.isfinite(uu)):
            raise DesignError(f"u_ff must be {m} finite forces (N), one per knot, got shape {np.shape(u_ff)}")
        xx = np.array(x_ref, dtype=float)
        if xx.shape == (n,):
            xx = np.tile(xx, (m, 1))
        if xx.shape != (m, n) or not np.all(np.isfinite(xx)):
            raise DesignError(
                f"x_ref must be finite states of shape ({m}, {n}), one per knot, got {np.shape(x_ref)}"
            )
        check.positive("sample_time", sample_time, allow_none=True, unit="s", error=DesignError)
        for key, value in (("t", tt), ("K", KK), ("u_ff", uu), ("x_plan", xx)):
            value.setflags(write=False)
            object.__setattr__(self, key, value)
        object.__setattr__(self, "sample_time", None if sample_time is None else float(sample_time))
        object.__setattr__(self, "name", str(name))

    @classmethod
    def from_state_feedback(cls, ctrl: StateFeedback) -> TimeVaryingFeedback:
        """The constant law of ``ctrl`` as a one-knot table (same forces everywhere)."""
        return cls([0.0], ctrl.K[None], [ctrl.u_eq], ctrl.x_ref[None], ctrl.sample_time, ctrl.name)

    @property
    def x_ref(self) -> np.ndarray:
        """(n,) the reference where the table ends."""
        return self.x_plan[-1]

    @property
    def u_eq(self) -> float:
        """The feed-forward force (N) of the last knot."""
        return float(self.u_ff[-1])

    @property
    def weights(self) -> None:
        """None: a table of gains has no design weights."""
        return None

    def knot(self, t: float) -> tuple[int, float]:
        """Interval index i and weight w of time t (s), as the class docstring defines them."""
        m = self.t.size
        if m == 1 or t <= self.t[0]:
            return 0, 0.0
        if t >= self.t[-1]:
            return m - 2, 1.0
        i = int(np.searchsorted(self.t, t, side="right")) - 1
        return i, float((t - self.t[i]) / (self.t[i + 1] - self.t[i]))

    def at(self, t: float) -> tuple[np.ndarray, float, np.ndarray]:
        """``K(t)`` (n,), ``u_ff(t)`` and ``x_ref(t)`` (n,) at time t (s)."""
        i, w = self.knot(t)
        if self.t.size == 1:
            return self.K[0, 0], float(self.u_ff[0]), self.x_plan[0]
        j = i + 1
        return (
            (1.0 - w) * self.K[i, 0] + w * self.K[j, 0],
            float((1.0 - w) * self.u_ff[i] + w * self.u_ff[j]),
            (1.0 - w) * self.x_plan[i] + w * self.x_plan[j],
        )

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray | float:
        """Force (N) at time t (s) for a state (n,) -> float, or states (k, n) -> (k,)."""
        K, u_ff, ref = self.at(t)
        u = u_ff - (np.asarray(x, dtype=float) - ref) @ K
        return float(u) if np.ndim(u) == 0 else u

    def with_setpoint(self, x_ref: Any) -> TimeVaryingFeedback:
        """The same law with the whole reference shifted to end at ``x_ref``.

        Parameters
        ----------
        x_ref : array_like, shape (n,)
            The new end set-point.

        Returns
        -------
        TimeVaryingFeedback
            The shifted law; gains and feed-forward unchanged.

        Raises
        ------
        DesignError
            When the shift is not one the plant allows: only the cart position and whole turns of
            either angle may change; any other change would ask the plan to track states it was not
            made for.
        """
        target = np.array(x_ref, dtype=float)
        if target.shape != self.x_ref.shape or not np.all(np.isfinite(target)):
            raise DesignError(f"x_ref must be a finite state of shape {self.x_ref.shape}")
        delta = target - self.x_ref
        turns = delta[2::2] / (2 * np.pi)
        if np.any(delta[1::2] != 0) or np.any(np.abs(turns - np.round(turns)) > 1e-12):
            raise DesignError(
                "a time-varying feedback can only be shifted in cart position or by whole turns of the angles"
            )
        return TimeVaryingFeedback(
            self.t, self.K, self.u_ff, self.x_plan + delta, self.sample_time, self.name
        )

    def closed_loop_poles(self, model: LinearModel) -> np.ndarray:
        """Eigenvalues of A - B K of the end gain on ``model`` (the catch), sorted by real part."""
        return sorted_eigenvalues(model.A - model.B @ self.K[-1])

    def linear_law(self) -> AffineLaw:
        """This law for ``simulate_batch``: the shared ``feedback`` (itself)."""
        return AffineLaw(feedback=self)

    def describe(self) -> dict[str, Any]:
        """JSON-ready summary (type, name, knots, time span, end set-point, sample time)."""
        return {
            "type": "time-varying",
            "name": self.name,
            "knots": int(self.t.size),
            "t_span": [float(self.t[0]), float(self.t[-1])],
            "x_ref": self.x_ref.tolist(),
            "u_eq": self.u_eq,
            "K_final": self.K[-1, 0].tolist(),
            "sample_time": self.sample_time,
        }


@dataclass(frozen=True, eq=False)
class OpenLoop:
    """A force that ignores the state: ``u = force`` (N), or ``u = force(t)`` for a schedule.

    The controller of passive runs (``OpenLoop()`` applies 0 N) and of replayed open-loop plans.

    Parameters
    ----------
    force : float or callable, optional
        The constant force (N), default 0, or a schedule ``force(t)`` of time ``t`` (s) in N.
    x_ref : ndarray, shape (n,), optional
        The set-point the run's metrics measure against (default zeros (6,), the double's
        upright; for N links give 2 N + 2 zeros, or ``x_ref`` to the simulation); the force
        ignores it.
    name : str, optional
        A label, default ``"open-loop"``.
    sample_time : float, optional
        Period (s) at which the force is sampled and held; None (default): continuous.
    """

    force: float | Callable[[float], float] = 0.0
    x_ref: np.ndarray = field(default_factory=lambda: np.zeros(6))
    name: str = "open-loop"
    sample_time: float | None = None

    estimator: ClassVar[None] = None

    @property
    def u_eq(self) -> float:
        """0.0: an open loop has no feed-forward at the set-point."""
        return 0.0

    @property
    def weights(self) -> None:
        """None: an open loop has no design weights."""
        return None

    def __call__(self, t: float, x: np.ndarray) -> float | np.ndarray:
        """Force (N) at time ``t`` (s): a float for a state (n,), an array (k,) for states (k, n)."""
        u = float(self.force(t)) if callable(self.force) else float(self.force)
        return u if np.ndim(x) == 1 else np.full(len(x), u)

    def with_setpoint(self, x_ref: Any) -> OpenLoop:
        """The same force with another set-point ``x_ref`` (n,) for the metrics."""
        return OpenLoop(self.force, np.array(x_ref, dtype=float), self.name, self.sample_time)

    def closed_loop_poles(self, model: LinearModel) -> np.ndarray:
        """The open loop's poles: the eigenvalues of A on ``model``, sorted by real part."""
        return sorted_eigenvalues(model.A)

    def linear_law(self) -> None:
        """None: a force schedule is no state-feedback law."""
        return None

    def describe(self) -> dict[str, Any]:
        """JSON-ready summary: type, name, force (N, or ``"schedule"``) and sample time."""
        force = "schedule" if callable(self.force) else float(self.force)
        return {"type": "open-loop", "name": self.name, "force": force, "sample_time": self.sample_time}
