"""State-feedback controllers: LQR, discrete LQR, pole placement and time-varying feedback.

Every controller here satisfies :class:`dipcontrol.contract.Controller`: a callable
``u = controller(t, x)`` (N) for states (6,) or (N, 6), carrying its gain ``K``, set-point
``x_ref`` (6,), name and, for sampled controllers, ``sample_time``.
:class:`TimeVaryingFeedback` is the affine law ``u = u_ff(t) - K(t) (x - x_ref(t))`` of a
tracked plan (swing-up + TVLQR); a constant :class:`StateFeedback` is its one-knot case.
The Riccati equations are solved by SciPy and Ackermann's formula comes from python-control;
what is written here is the checking that turns their failures into one clear sentence.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import scipy.linalg

from dipcontrol import _validation as check
from dipcontrol.errors import DipcontrolError
from dipcontrol.linear import LinearModel


class DesignError(DipcontrolError):
    """A controller cannot be designed from the given model and weights or poles."""


def square_matrix(name: str, value: Any, n: int) -> np.ndarray:
    """A (n, n) float matrix from a matrix, a diagonal (n,) or a scalar (n == 1)."""
    arr = np.array(value, dtype=float)
    if arr.ndim == 0 and n == 1:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1 and arr.shape == (n,):
        arr = np.diag(arr)
    if arr.shape != (n, n):
        raise DesignError(
            f"{name} must be a {n}x{n} matrix or its {n} diagonal entries, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise DesignError(f"{name} contains NaN or inf")
    scale = max(1.0, np.abs(arr).max())
    if np.abs(arr - arr.T).max() > 1e-10 * scale:
        raise DesignError(f"{name} is not symmetric; use (M + M.T) / 2 or a diagonal")
    return (arr + arr.T) / 2


def check_weights(Q: Any, R: Any, n: int, m: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Validate LQR weights: Q (n, n) symmetric PSD, R (m, m) symmetric positive definite."""
    Qm, Rm = square_matrix("Q", Q, n), square_matrix("R", R, m)
    q_eig = np.linalg.eigvalsh(Qm)
    if q_eig.min() < -1e-12 * max(1.0, np.abs(q_eig).max()):
        raise DesignError(
            f"Q is not positive semidefinite (smallest eigenvalue {q_eig.min():.3g}); "
            "state weights must be >= 0"
        )
    r_eig = np.linalg.eigvalsh(Rm)
    if r_eig.min() <= 0:
        raise DesignError(
            f"R is not positive definite (smallest eigenvalue {r_eig.min():.3g}); "
            "the input weight must be > 0"
        )
    return Qm, Rm


def unreached_unstable_modes(
    A: np.ndarray, other: np.ndarray, stacked_rows: bool, continuous: bool
) -> list[complex]:
    """PBH test: eigenvalues of A in the closed unstable region that ``other`` does not reach."""
    n = A.shape[0]
    eig = np.linalg.eigvals(A)
    unstable = eig[eig.real >= -1e-9] if continuous else eig[np.abs(eig) >= 1 - 1e-9]
    bad = []
    for lam in unstable:
        pencil = A - lam * np.eye(n)
        test = np.vstack([pencil, other]) if stacked_rows else np.hstack([pencil, other])
        if np.linalg.matrix_rank(test, tol=1e-9 * max(1.0, np.abs(test).max())) < n:
            bad.append(complex(lam))
    return bad


def psd_sqrt(M: np.ndarray) -> np.ndarray:
    """Symmetric square root of a symmetric positive semidefinite matrix (negative noise clipped)."""
    w, v = np.linalg.eigh(M)
    return (v * np.sqrt(np.clip(w, 0, None))) @ v.T


def check_stabilizable_detectable(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, continuous: bool = True
) -> None:
    """Raise DesignError unless (A, B) is stabilisable and (Q^1/2, A) detectable (PBH tests)."""
    bad = unreached_unstable_modes(A, B, stacked_rows=False, continuous=continuous)
    if bad:
        raise DesignError(
            f"(A, B) is not stabilisable: unstable mode(s) {format_modes(bad)} cannot be moved by the input"
        )
    bad = unreached_unstable_modes(A, psd_sqrt(Q), stacked_rows=True, continuous=continuous)
    if bad:
        raise DesignError(
            f"(Q^1/2, A) is not detectable: unstable mode(s) {format_modes(bad)} are not "
            "weighted by Q; give those states a positive weight"
        )


def format_modes(values: list[complex]) -> str:
    return ", ".join(f"{v.real:.4g}{v.imag:+.4g}j" if abs(v.imag) > 0 else f"{v.real:.4g}" for v in values)


@dataclass(frozen=True, eq=False)
class StateFeedback:
    """``u = u_eq - K (x - x_ref)``, optionally sampled with zero-order hold.

    Attributes
    ----------
    K : (1, 6) gain (N per state unit)
    x_ref : (6,) set-point state (the cart set-point is x_ref[0], m)
    name : label used in tables and reports
    sample_time : controller period (s) for a sampled controller, None for continuous
    u_eq : feed-forward force at the equilibrium (N), 0 upright
    """

    K: np.ndarray
    x_ref: np.ndarray = field(default_factory=lambda: np.zeros(6))
    name: str = "state-feedback"
    sample_time: float | None = None
    u_eq: float = 0.0

    #: State feedback: the loop passes the (measured) state itself.
    estimator: ClassVar[None] = None

    @property
    def weights(self) -> tuple[np.ndarray, float] | None:
        """(Q, R) of the design, or None for a gain without a cost (see the contract)."""
        return None

    def __post_init__(self) -> None:
        K = np.atleast_2d(np.array(self.K, dtype=float))
        if K.shape[0] != 1 or not np.all(np.isfinite(K)):
            raise DesignError(f"K must be a finite (1, n) gain, got shape {K.shape}")
        x_ref = np.array(self.x_ref, dtype=float)
        if x_ref.shape != (K.shape[1],) or not np.all(np.isfinite(x_ref)):
            raise DesignError(f"x_ref must be a finite state of shape ({K.shape[1]},)")
        check.positive("sample_time", self.sample_time, allow_none=True, unit="s", error=DesignError)
        for name, arr in (("K", K), ("x_ref", x_ref)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray | float:
        """Force (N) for a state (6,) -> float, or states (N, 6) -> (N,)."""
        u = self.u_eq - (np.asarray(x, dtype=float) - self.x_ref) @ self.K[0]
        return float(u) if np.ndim(u) == 0 else u

    def with_setpoint(self, x_ref: np.ndarray | list) -> StateFeedback:
        """The same controller (same design data) tracking another set-point state."""
        x_ref = np.array(x_ref, dtype=float)
        if x_ref.shape != self.x_ref.shape or not np.all(np.isfinite(x_ref)):
            raise DesignError(f"x_ref must be a finite state of shape {self.x_ref.shape}")
        x_ref.setflags(write=False)
        other = copy.copy(self)
        object.__setattr__(other, "x_ref", x_ref)
        return other

    def closed_loop_poles(self, model: LinearModel) -> np.ndarray:
        """Eigenvalues of A - B K on ``model`` (continuous-time), sorted by real part."""
        eig = np.linalg.eigvals(model.A - model.B @ self.K)
        return eig[np.lexsort((eig.imag, eig.real))]

    def describe(self) -> dict[str, Any]:
        """JSON-ready description (type, name, gain, set-point and design inputs)."""
        return {
            "type": "gain",
            "name": self.name,
            "K": self.K[0].tolist(),
            "x_ref": self.x_ref.tolist(),
            "sample_time": self.sample_time,
        }


@dataclass(frozen=True, eq=False, init=False)
class LQR(StateFeedback):
    """Continuous-time LQR on a linear model: minimises the integral of x'Qx + u'Ru.

    ``LQR(model, Q, R)`` with Q (6, 6) or its diagonal (6,), R scalar or (1, 1).
    Attributes: K (1, 6), S (6, 6) CARE solution, Q, R, poles (closed loop).
    """

    S: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    poles: np.ndarray

    def __init__(self, model: LinearModel, Q: Any, R: Any, x_ref: Any = None, name: str = "lqr") -> None:
        n, m = model.B.shape
        Qm, Rm = check_weights(Q, R, n, m)
        check_stabilizable_detectable(model.A, model.B, Qm)
        S = scipy.linalg.solve_continuous_are(model.A, model.B, Qm, Rm)
        K = np.linalg.solve(Rm, model.B.T @ S)
        _check_riccati_residual(model.A.T @ S + S @ model.A - S @ model.B @ K + Qm, S)
        _init_design(self, K, x_ref, name, model, None, S=S, Q=Qm, R=Rm)

    @property
    def weights(self) -> tuple[np.ndarray, float]:
        return self.Q, float(self.R[0, 0])

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "type": "lqr", "Q": self.Q.tolist(), "R": self.R.tolist()}


@dataclass(frozen=True, eq=False, init=False)
class DLQR(StateFeedback):
    """Discrete LQR for the zero-order-hold discretisation of ``model`` at period ``dt`` (s).

    Attributes: K (1, 6), S (6, 6) DARE solution, Q, R, Ad, Bd, poles (discrete closed loop, z-plane).
    """

    S: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    poles: np.ndarray

    def __init__(
        self, model: LinearModel, Q: Any, R: Any, dt: float, x_ref: Any = None, name: str = "dlqr"
    ) -> None:
        check.positive("sample time dt", dt, unit="s", error=DesignError)
        n, m = model.B.shape
        Qm, Rm = check_weights(Q, R, n, m)
        Ad, Bd = zoh(model.A, model.B, dt)
        check_stabilizable_detectable(Ad, Bd, Qm, continuous=False)
        S = scipy.linalg.solve_discrete_are(Ad, Bd, Qm, Rm)
        K = np.linalg.solve(Rm + Bd.T @ S @ Bd, Bd.T @ S @ Ad)
        _check_riccati_residual(Ad.T @ S @ Ad - S - Ad.T @ S @ Bd @ K + Qm, S)
        _init_design(self, K, x_ref, name, model, dt, S=S, Q=Qm, R=Rm, Ad=Ad, Bd=Bd)
        eig = np.linalg.eigvals(Ad - Bd @ self.K)
        object.__setattr__(self, "poles", eig[np.lexsort((eig.imag, eig.real))])

    @property
    def weights(self) -> tuple[np.ndarray, float]:
        return self.Q, float(self.R[0, 0])

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "type": "dlqr", "Q": self.Q.tolist(), "R": self.R.tolist()}


@dataclass(frozen=True, eq=False, init=False)
class PolePlacement(StateFeedback):
    """State feedback placing the closed-loop poles of ``model`` (method "acker" or "place").

    Ackermann's formula (python-control) handles repeated poles such as the paper's
    ``[-4 +- 4.08j, -8, -8, -8, -8]``; "place" (SciPy's ``place_poles``) needs distinct poles for
    a single input. The result is verified through the characteristic polynomial of A - B K:
    its coefficients must match those of the requested poles to ``POLY_RTOL`` (relative to the
    largest coefficient), a test that stays well-conditioned for repeated poles, whose
    eigenvalues are only accurate to about (machine epsilon)^(1/multiplicity).
    Attributes: K (1, 6), requested (sorted requested poles), poles (achieved eigenvalues).
    """

    requested: np.ndarray
    poles: np.ndarray
    method: str

    POLY_RTOL = 1e-6

    def __init__(
        self,
        model: LinearModel,
        poles: Any,
        method: str = "acker",
        x_ref: Any = None,
        name: str = "pole-placement",
    ) -> None:
        p = np.asarray(poles, dtype=complex).ravel()
        n = model.n_states
        if p.shape != (n,) or not np.all(np.isfinite(p)):
            raise DesignError(f"give exactly {n} finite poles, got {p.size}")
        if not np.allclose(np.sort_complex(p), np.sort_complex(p.conj())):
            raise DesignError("complex poles must come in conjugate pairs")
        if not model.is_controllable():
            raise DesignError(
                f"the model is not controllable (rank {model.controllability_rank()} "
                f"of {n}); poles cannot be placed"
            )
        if method == "acker":
            import control  # deferred: slow to import

            K = np.asarray(control.acker(model.A, model.B, p), dtype=float)
        elif method == "place":
            import scipy.signal

            try:
                K = scipy.signal.place_poles(model.A, model.B, p).gain_matrix
            except ValueError as exc:
                raise DesignError(f"place: {exc} (use method='acker' for repeated poles)") from None
        else:
            raise DesignError(f"unknown pole-placement method {method!r}; use 'acker' or 'place'")
        want = np.real(np.poly(p))
        got = np.real(np.poly(model.A - model.B @ np.atleast_2d(K)))
        err = np.abs(got - want).max() / np.abs(want).max()
        if err > self.POLY_RTOL:
            raise DesignError(
                f"pole placement missed the requested poles (characteristic "
                f"polynomial error {err:.2g} > {self.POLY_RTOL:g})"
            )
        _init_design(
            self, K, x_ref, name, model, None, requested=p[np.lexsort((p.imag, p.real))], method=method
        )

    def describe(self) -> dict[str, Any]:
        return {
            **super().describe(),
            "type": "poles",
            "method": self.method,
            "poles": [[float(p.real), float(p.imag)] for p in self.requested],
        }


def _init_design(
    obj: StateFeedback,
    K: np.ndarray,
    x_ref: Any,
    name: str,
    model: LinearModel,
    sample_time: float | None,
    **extra: Any,
) -> None:
    """Fill a frozen design object: base fields, then its own, then the closed-loop poles."""
    StateFeedback.__init__(
        obj,
        K=np.atleast_2d(K),
        x_ref=np.zeros(model.n_states) if x_ref is None else x_ref,
        name=name,
        sample_time=sample_time,
        u_eq=model.u_eq,
    )
    for key, value in extra.items():
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
        object.__setattr__(obj, key, value)
    if "poles" not in extra:
        object.__setattr__(obj, "poles", obj.closed_loop_poles(model))


def _check_riccati_residual(residual: np.ndarray, S: np.ndarray) -> None:
    if not np.all(np.isfinite(S)) or np.abs(residual).max() > 1e-6 * max(1.0, np.abs(S).max()):
        raise DesignError(
            "the Riccati equation has no accurate stabilising solution for these "
            "weights (ill-conditioned); rescale Q and R"
        )


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation: Ad = e^(A dt), Bd = integral_0^dt e^(A s) ds B."""
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A * dt, B * dt
    e = scipy.linalg.expm(block)
    return e[:n, :n], e[:n, n:]


@dataclass(frozen=True, eq=False, init=False)
class TimeVaryingFeedback:
    """``u = u_ff(t) - K(t) (x - x_ref(t))``: an affine feedback given as tables on a time grid.

    The form of a tracked plan (a swing-up and its TVLQR); a constant ``StateFeedback`` is the
    one-knot case (``from_state_feedback``). Between knots every table is interpolated
    linearly, ``v(t) = (1 - w) v[i] + w v[i + 1]`` with ``w = (t - t[i]) / (t[i + 1] - t[i])``
    for ``t[i] <= t < t[i + 1]``; before ``t[0]`` and from ``t[-1]`` on the end values hold,
    so after the plan the law is the constant feedback of its last knot (the hand-off).
    The batch kernel (:mod:`dipcontrol.sim.batch`) evaluates the same formula.

    Parameters
    ----------
    t : (m,) strictly increasing knot times, s (m >= 1)
    K : (m, 1, 6) or (m, 6) gains, N per state unit
    u_ff : (m,) feed-forward forces, N
    x_ref : (m, 6) reference states
    sample_time : controller period, s (zero-order hold), None for continuous
    name : label

    Attributes ``t``, ``K`` (m, 1, 6), ``u_ff`` (m,), ``x_plan`` (m, 6) are read-only arrays;
    ``x_ref`` (6,) and ``u_eq`` are the end values (the contract's set-point).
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
        if KK.shape == (m, 6):
            KK = KK[:, None, :]
        if KK.shape != (m, 1, 6) or not np.all(np.isfinite(KK)):
            raise DesignError(
                f"K must be finite gains of shape ({m}, 1, 6) or ({m}, 6), one per knot, got {np.shape(K)}"
            )
        uu = np.array(u_ff, dtype=float).reshape(-1) if np.ndim(u_ff) else np.full(m, u_ff, float)
        if uu.shape != (m,) or not np.all(np.isfinite(uu)):
            raise DesignError(f"u_ff must be {m} finite forces (N), one per knot, got shape {np.shape(u_ff)}")
        xx = np.array(x_ref, dtype=float)
        if xx.shape == (6,):
            xx = np.tile(xx, (m, 1))
        if xx.shape != (m, 6) or not np.all(np.isfinite(xx)):
            raise DesignError(
                f"x_ref must be finite states of shape ({m}, 6), one per knot, got {np.shape(x_ref)}"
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
        """(6,) the reference where the table ends."""
        return self.x_plan[-1]

    @property
    def u_eq(self) -> float:
        return float(self.u_ff[-1])

    @property
    def weights(self) -> None:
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
        """``K(t)`` (6,), ``u_ff(t)`` and ``x_ref(t)`` (6,) at time t (s)."""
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
        """Force (N) at time t (s) for a state (6,) -> float, or states (N, 6) -> (N,)."""
        K, u_ff, ref = self.at(t)
        u = u_ff - (np.asarray(x, dtype=float) - ref) @ K
        return float(u) if np.ndim(u) == 0 else u

    def with_setpoint(self, x_ref: Any) -> TimeVaryingFeedback:
        """The same law with the whole reference shifted to end at ``x_ref`` (6,).

        Only shifts the plant allows are accepted: the cart position, and whole turns of either
        angle; any other change would ask the plan to track states it was not made for.
        """
        target = np.array(x_ref, dtype=float)
        if target.shape != (6,) or not np.all(np.isfinite(target)):
            raise DesignError("x_ref must be a finite state of shape (6,)")
        delta = target - self.x_ref
        turns = delta[[2, 4]] / (2 * np.pi)
        if np.any(delta[[1, 3, 5]] != 0) or np.any(np.abs(turns - np.round(turns)) > 1e-12):
            raise DesignError(
                "a time-varying feedback can only be shifted in cart position or by whole turns of the angles"
            )
        return TimeVaryingFeedback(
            self.t, self.K, self.u_ff, self.x_plan + delta, self.sample_time, self.name
        )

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

    The controller of passive runs (``OpenLoop()`` applies 0 N) and of replayed open-loop
    plans; ``x_ref`` (6,) only names the set-point the run's metrics measure against.
    """

    force: float | Callable[[float], float] = 0.0
    x_ref: np.ndarray = field(default_factory=lambda: np.zeros(6))
    name: str = "open-loop"
    sample_time: float | None = None

    estimator: ClassVar[None] = None

    @property
    def u_eq(self) -> float:
        return 0.0

    @property
    def weights(self) -> None:
        return None

    def __call__(self, t: float, x: np.ndarray) -> float | np.ndarray:
        u = float(self.force(t)) if callable(self.force) else float(self.force)
        return u if np.ndim(x) == 1 else np.full(len(x), u)

    def with_setpoint(self, x_ref: Any) -> OpenLoop:
        return OpenLoop(self.force, np.array(x_ref, dtype=float), self.name, self.sample_time)

    def describe(self) -> dict[str, Any]:
        force = "schedule" if callable(self.force) else float(self.force)
        return {"type": "open-loop", "name": self.name, "force": force, "sample_time": self.sample_time}
