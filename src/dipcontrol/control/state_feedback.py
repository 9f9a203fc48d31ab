"""Constant state-feedback controllers: LQR, discrete LQR and pole placement.

Every controller here satisfies :class:`dipcontrol.control.contract.Controller`: a callable
``u = controller(t, x)`` (N) for states (n,) or (k, n), carrying its gain ``K``, set-point
``x_ref`` (n,), name and, for sampled controllers, ``sample_time``; n = 2 N + 2 for N links (6
for the double), taken from the model the design is made on.
The Riccati equations are solved by SciPy and Ackermann's formula comes from python-control;
what is written here is the checking that turns their failures into one clear sentence.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import scipy.linalg

from dipcontrol import validation as check
from dipcontrol.control.contract import AffineLaw
from dipcontrol.errors import DesignError, warn_deprecated
from dipcontrol.model import linear
from dipcontrol.model.linear import LinearModel, sorted_eigenvalues
from dipcontrol.validation import check_weights


def check_stabilizable_detectable(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, continuous: bool = True
) -> None:
    """Raise DesignError unless (A, B) is stabilisable and (Q^1/2, A) detectable (PBH tests)."""
    bad = linear.unreached_unstable_modes(A, B, stacked_rows=False, continuous=continuous)
    if bad:
        raise DesignError(
            f"(A, B) is not stabilisable: unstable mode(s) {linear.format_modes(bad)} cannot be "
            "moved by the input"
        )
    bad = linear.unreached_unstable_modes(A, linear.psd_sqrt(Q), stacked_rows=True, continuous=continuous)
    if bad:
        raise DesignError(
            f"(Q^1/2, A) is not detectable: unstable mode(s) {linear.format_modes(bad)} are not "
            "weighted by Q; give those states a positive weight"
        )


@dataclass(frozen=True, eq=False)
class StateFeedback:
    """A constant state feedback ``u = u_eq - K (x - x_ref)``, optionally sampled with a zero-order hold.

    Parameters
    ----------
    K : ndarray, shape (1, n)
        The gain (N per state unit), n = 2 N + 2.
    x_ref : ndarray, shape (n,), optional
        The set-point state; the cart set-point is ``x_ref[0]`` (m). Default zeros (upright).
    name : str, optional
        Label used in tables and reports; default ``"state-feedback"``.
    sample_time : float, optional
        Controller period (s) of a sampled controller; None (default) for continuous time.
    u_eq : float, optional
        Feed-forward force at the equilibrium (N); default 0 (upright).

    Attributes
    ----------
    estimator : None
        State feedback: the loop passes the (measured) state itself.
    poles : ndarray or None
        The design's own closed-loop poles (set by LQR, DLQR and PolePlacement); None for a
        plain gain.
    """

    K: np.ndarray
    x_ref: np.ndarray | None = None
    name: str = "state-feedback"
    sample_time: float | None = None
    u_eq: float = 0.0

    #: State feedback: the loop passes the (measured) state itself.
    estimator: ClassVar[None] = None
    #: The design's own closed-loop poles (set by LQR, DLQR and PolePlacement); None for a gain.
    poles: ClassVar[np.ndarray | None] = None

    @property
    def weights(self) -> tuple[np.ndarray, float] | None:
        """(Q, R) of the design, or None for a gain without a cost (see the contract)."""
        return None

    def __post_init__(self) -> None:
        K = np.atleast_2d(np.array(self.K, dtype=float))
        if K.shape[0] != 1 or not np.all(np.isfinite(K)):
            raise DesignError(f"K must be a finite (1, n) gain, got shape {K.shape}")
        x_ref = np.zeros(K.shape[1]) if self.x_ref is None else np.array(self.x_ref, dtype=float)
        if x_ref.shape != (K.shape[1],) or not np.all(np.isfinite(x_ref)):
            raise DesignError(f"x_ref must be a finite state of shape ({K.shape[1]},)")
        check.positive("sample_time", self.sample_time, allow_none=True, unit="s", error=DesignError)
        for name, arr in (("K", K), ("x_ref", x_ref)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray | float:
        """Force (N) for a state (n,) -> float, or states (k, n) -> (k,)."""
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
        """The design's poles (``poles``), else the eigenvalues of A - B K on ``model``
        (continuous time), sorted by real part."""
        return self.poles if self.poles is not None else sorted_eigenvalues(model.A - model.B @ self.K)

    def linear_law(self) -> AffineLaw:
        """This law for ``simulate_batch``: ``K`` (n,), ``x_ref`` (n,), ``u_eq`` (N)."""
        return AffineLaw(K=self.K[0], x_ref=self.x_ref, u_eq=self.u_eq)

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
    """Continuous-time LQR on a linear model: minimises the integral of ``x'Qx + u'Ru``.

    Parameters
    ----------
    model : LinearModel
        The linearisation the design is made on.
    Q : array_like, shape (n, n) or (n,)
        State weight, or its diagonal.
    R : float or array_like, shape (1, 1)
        Force weight (1/N^2).
    x_ref : array_like, shape (n,), optional
        Set-point; default zeros.
    name : str, optional
        Label; default ``"lqr"``.

    Attributes
    ----------
    K : ndarray, shape (1, n)
        The optimal gain ``R^-1 B' S``.
    S : ndarray, shape (n, n)
        The CARE solution.
    Q : ndarray, shape (n, n)
        The state weight.
    R : ndarray, shape (1, 1)
        The force weight.
    poles : ndarray of complex, shape (n,)
        The closed-loop poles (1/s).

    Raises
    ------
    DesignError
        On bad weights, a model that is not stabilisable or detectable with these weights, or
        a Riccati solution that fails its residual check.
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
        """``(Q (n, n), R)`` of the design, ``R`` as a float (1/N^2)."""
        return self.Q, float(self.R[0, 0])

    def describe(self) -> dict[str, Any]:
        """JSON-ready summary: the state-feedback entries, type ``"lqr"``, ``Q`` and ``R``."""
        return {**super().describe(), "type": "lqr", "Q": self.Q.tolist(), "R": self.R.tolist()}


@dataclass(frozen=True, eq=False, init=False)
class DLQR(StateFeedback):
    """Discrete LQR for the zero-order-hold discretisation of ``model`` at period ``dt``.

    Parameters
    ----------
    model : LinearModel
        The continuous-time linearisation; it is discretised with a zero-order hold.
    Q : array_like, shape (n, n) or (n,)
        State weight, or its diagonal.
    R : float or array_like, shape (1, 1)
        Force weight (1/N^2).
    dt : float
        Sample period (s), > 0; the controller's ``sample_time``.
    x_ref : array_like, shape (n,), optional
        Set-point; default zeros.
    name : str, optional
        Label; default ``"dlqr"``.

    Attributes
    ----------
    K : ndarray, shape (1, n)
        The optimal gain.
    S : ndarray, shape (n, n)
        The DARE solution.
    Q, R : ndarray
        The weights, (n, n) and (1, 1).
    Ad, Bd : ndarray
        The discretised model, (n, n) and (n, 1).
    poles : ndarray of complex, shape (n,)
        The discrete closed-loop poles (z-plane).

    Raises
    ------
    DesignError
        On a bad period or weights, a discretised model that is not stabilisable or detectable,
        or a Riccati solution that fails its residual check.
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
        Ad, Bd = model.discretize(dt)
        check_stabilizable_detectable(Ad, Bd, Qm, continuous=False)
        S = scipy.linalg.solve_discrete_are(Ad, Bd, Qm, Rm)
        K = np.linalg.solve(Rm + Bd.T @ S @ Bd, Bd.T @ S @ Ad)
        _check_riccati_residual(Ad.T @ S @ Ad - S - Ad.T @ S @ Bd @ K + Qm, S)
        _init_design(self, K, x_ref, name, model, dt, S=S, Q=Qm, R=Rm, Ad=Ad, Bd=Bd)
        object.__setattr__(self, "poles", sorted_eigenvalues(Ad - Bd @ self.K))

    @property
    def weights(self) -> tuple[np.ndarray, float]:
        """``(Q (n, n), R)`` of the design, ``R`` as a float (1/N^2)."""
        return self.Q, float(self.R[0, 0])

    def describe(self) -> dict[str, Any]:
        """JSON-ready summary: the state-feedback entries, type ``"dlqr"``, ``Q`` and ``R``."""
        return {**super().describe(), "type": "dlqr", "Q": self.Q.tolist(), "R": self.R.tolist()}


@dataclass(frozen=True, eq=False, init=False)
class PolePlacement(StateFeedback):
    """State feedback placing the closed-loop poles of ``model``.

    Parameters
    ----------
    model : LinearModel
        The linearisation; it must be controllable.
    poles : array_like of complex, shape (n,)
        The requested poles (1/s), finite, complex ones in conjugate pairs.
    method : {"acker", "place"}, optional
        Ackermann's formula (python-control, default), which handles repeated poles such as the
        paper's ``[-4 +- 4.08j, -8, -8, -8, -8]``; or SciPy's ``place_poles``, which needs
        distinct poles for a single input.
    x_ref : array_like, shape (n,), optional
        Set-point; default zeros.
    name : str, optional
        Label; default ``"pole-placement"``.

    Attributes
    ----------
    K : ndarray, shape (1, n)
        The gain.
    requested : ndarray of complex, shape (n,)
        The requested poles, sorted.
    poles : ndarray of complex, shape (n,)
        The achieved eigenvalues of ``A - B K``.

    Raises
    ------
    DesignError
        On bad poles, an uncontrollable model, an unknown method, or a placement that misses the
        requested poles.

    Notes
    -----
    The result is verified through the characteristic polynomial of ``A - B K``: its
    coefficients must match those of the requested poles to ``POLY_RTOL`` (relative to the
    largest coefficient), a test that stays well-conditioned for repeated poles, whose
    eigenvalues are only accurate to about (machine epsilon)^(1/multiplicity).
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
        """JSON-ready summary: the state-feedback entries, type ``"poles"``, method and requested poles."""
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


_MOVED = {
    "psd_sqrt": "dipcontrol.model.linear.psd_sqrt",
    "unreached_unstable_modes": "dipcontrol.model.linear.unreached_unstable_modes",
    "format_modes": "dipcontrol.model.linear.format_modes",
    "zoh": "LinearModel(A, B, C, D).discretize(dt)",
}


def _zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Ad, Bd)`` of the previous release's ``zoh(A, B, dt)``: :meth:`LinearModel.discretize`."""
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    return LinearModel(A, B, np.eye(A.shape[0]), np.zeros((A.shape[0], B.shape[1]))).discretize(dt)


def __getattr__(name: str) -> Any:
    """The helpers that moved to :mod:`dipcontrol.model.linear`, kept for one release with a
    :class:`DeprecationWarning`."""
    if name not in _MOVED:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    warn_deprecated(f"dipcontrol.control.state_feedback.{name}", f"use {_MOVED[name]}", stacklevel=3)
    return _zoh if name == "zoh" else getattr(linear, name)
