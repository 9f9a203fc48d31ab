"""Steady-state Kalman filters, continuous and discrete, for output feedback.

A real rig measures ``y = C x = [x, theta1, ..., thetaN]`` (encoders), not the velocities, so the
state feedback of :mod:`dipcontrol.control.state_feedback` needs an estimate ``xhat``:

* :class:`KalmanFilter` -- continuous time, ``dxhat/dt = A (xhat - x_eq) + B (u - u_eq)
  + L (y - C xhat)``, integrated by the simulator as extra ODE states (:meth:`estimator_rhs`);
* :class:`DiscreteKalmanFilter` -- for the zero-order-hold model at period ``dt``, used once per
  sample as ``xhat_filt = update(xhat_pred, y)`` then ``xhat_pred = predict(xhat_filt, u)``;

The Riccati equations are solved by SciPy (on the dual, estimation problem); what is written here
is the checking that turns their failures into one clear sentence, the two discrete gain forms
(python-control's ``dlqe`` returns only the predictor gain) and the noise discretisation.
All estimators assume ``y = C x`` (D = 0, true of the cart-pendulum models) and noise entering the
state derivative directly (G = I), with no correlation between process and measurement noise.
Shapes follow the model: n = 2 N + 2 states and p = N + 1 outputs for N links (6 and 3 for the
double).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from dipcontrol import validation as check
from dipcontrol.errors import DesignError
from dipcontrol.model.linear import (
    LinearModel,
    format_modes,
    psd_sqrt,
    sorted_eigenvalues,
    unreached_unstable_modes,
)

RICCATI_RTOL = 1e-6
"""Largest Riccati residual accepted, relative to the largest term of the equation."""


def check_detectable_stabilizable(
    A: np.ndarray, C: np.ndarray, W: np.ndarray, continuous: bool = True
) -> None:
    """Raise DesignError unless (A, C) is detectable and (A, W^1/2) stabilisable (PBH tests).

    The second condition makes the steady-state filter the limit of the time-varying one from
    any initial covariance >= 0; without it an unstable mode free of process noise would be
    estimated ever more confidently, with a gain decaying to 0.
    """
    bad = unreached_unstable_modes(A, C, stacked_rows=True, continuous=continuous)
    if bad:
        raise DesignError(
            f"(A, C) is not detectable: unstable mode(s) {format_modes(bad)} are not seen "
            "in the measurements y = C x; measure more states"
        )
    w_half = psd_sqrt(W)
    # the rank tolerance is relative to the largest entry: scale W^1/2 (rank unchanged) so that,
    # like the filter gain, the test depends on W only up to scale (tiny SI variances are not 0)
    w_half /= max(np.abs(w_half).max(), np.finfo(float).tiny)
    bad = unreached_unstable_modes(A, w_half, stacked_rows=False, continuous=continuous)
    if bad:
        raise DesignError(
            f"(A, W^1/2) is not stabilisable: unstable mode(s) {format_modes(bad)} receive "
            "no process noise; give those states a positive variance in W"
        )


def process_noise_covariance(A: np.ndarray, W: Any, dt: float) -> np.ndarray:
    """Per-step covariance of ``integral_0^dt e^(A s) w(t - s) ds`` for white noise of intensity W.

    Van Loan's method (1978): with ``F = expm([[-A, W], [0, A']] dt)``,
    ``Wd = F22' F12 = integral_0^dt e^(A s) W e^(A' s) ds``. Use it to turn a continuous
    process-noise intensity W (n, n) (units of state^2 / s) into the W (n, n) per step that
    :class:`DiscreteKalmanFilter` expects.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    check.positive("sample time dt", dt, unit="s", error=DesignError)
    Wm = check.process_noise(W, n)
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n], block[:n, n:], block[n:, n:] = -A * dt, Wm * dt, A.T * dt
    F = scipy.linalg.expm(block)
    Wd = F[n:, n:].T @ F[:n, n:]
    return (Wd + Wd.T) / 2


@dataclass(frozen=True, eq=False, init=False)
class _SteadyStateFilter:
    """What both Kalman filters carry (see their docstrings for the meaning of each field)."""

    model: LinearModel
    W: np.ndarray
    V: np.ndarray
    L: np.ndarray
    P: np.ndarray
    poles: np.ndarray
    sample_time: float | None

    KIND = ""

    def start(self) -> _SteadyStateFilter:
        """The filter a loop runs (the contract's hook): itself, a steady-state filter has no memory."""
        return self

    def describe(self) -> dict[str, Any]:
        """JSON-ready description (type, gain L, noise covariances W and V, sample time)."""
        return {
            "type": self.KIND,
            "L": self.L.tolist(),
            "W": self.W.tolist(),
            "V": self.V.tolist(),
            "sample_time": self.sample_time,
        }


@dataclass(frozen=True, eq=False, init=False)
class KalmanFilter(_SteadyStateFilter):
    """Continuous-time steady-state Kalman filter (Kalman-Bucy) for ``model``.

    ``KalmanFilter(model, W, V)`` for ``dx/dt = A x + B u + w``, ``y = C x + v`` with white
    noises of intensity ``E[w(t) w(s)'] = W delta(t - s)`` (W (n, n) or (n,), state^2 / s:
    the noise enters the state derivative, G = I) and ``E[v v'] = V delta`` (V (p, p) or (p,),
    output^2 s). P solves ``A P + P A' - P C' V^-1 C P + W = 0``; ``L = P C' V^-1``.

    Attributes
    ----------
    model : the LinearModel the filter was designed on (x_eq, u_eq used by estimator_rhs)
    W (n, n), V (p, p) : noise intensities;  L (n, p) : gain;  P (n, n) : error covariance
    poles : eigenvalues of A - L C (1/s), sorted by real part
    sample_time : None (continuous)
    """

    KIND = "kalman"

    def __init__(self, model: LinearModel, W: Any, V: Any) -> None:
        A, C = model.A, _output_matrix(model)
        Wm, Vm = check.check_noise(W, V, *C.shape[::-1])
        check_detectable_stabilizable(A, C, Wm)
        P = _solve_riccati(scipy.linalg.solve_continuous_are, A, C, Wm, Vm)
        L = np.linalg.solve(Vm, C @ P).T
        _check_residual([A @ P, P @ A.T, -L @ C @ P, Wm])
        poles = _stable_poles(A - L @ C, continuous=True)
        freeze_fields(self, model=model, W=Wm, V=Vm, L=L, P=P, poles=poles, sample_time=None)

    def estimator_rhs(self, xhat: np.ndarray, u: np.ndarray | float, y: np.ndarray) -> np.ndarray:
        """dxhat/dt = A (xhat - x_eq) + B (u - u_eq) + L (y - C xhat), shape of ``xhat``.

        xhat (n,) or (k, n);  u : the force actually applied (after saturation), N, scalar or
        (k,);  y : measurement (p,) or (k, p).
        """
        xhat = np.asarray(xhat, dtype=float)
        innovation = np.asarray(y, dtype=float) - xhat @ self.model.C.T
        return self.model.dynamics(xhat, u) + innovation @ self.L.T


@dataclass(frozen=True, eq=False, init=False)
class DiscreteKalmanFilter(_SteadyStateFilter):
    """Steady-state Kalman filter for the zero-order-hold model at period ``dt`` (s).

    ``DiscreteKalmanFilter(model, W, V, dt)`` for ``x[k+1] = Ad x[k] + Bd u[k] + w[k]``,
    ``y[k] = C x[k] + v[k]`` with W = cov(w[k]) (n, n) or (n,) the process-noise covariance
    PER STEP (state^2; from a continuous intensity use :func:`process_noise_covariance`) and
    V = cov(v[k]) (p, p) or (p,) the measurement covariance per sample (output^2).

    Both gain forms are kept (MATLAB ``dlqe`` names M, P, Z):

    * filter (measurement-update) gain ``M = P C' (C P C' + V)^-1``:
      ``xhat[k|k] = xhat[k|k-1] + M (y[k] - C xhat[k|k-1])`` (:meth:`update`);
    * predictor gain ``L = Ad M`` -- what ``control.dlqe`` (python-control 0.10) returns:
      ``xhat[k+1|k] = Ad xhat[k|k-1] + Bd u[k] + L (y[k] - C xhat[k|k-1])``.

    Attributes
    ----------
    P (n, n) : a-priori covariance of x[k] - xhat[k|k-1], the DARE solution
    Z (n, n) : a-posteriori covariance of x[k] - xhat[k|k], ``P - M (C P C' + V) M'``
    Ad, Bd : the ZOH model;  poles : eigenvalues of Ad - L C (z-plane), sorted by real part
    sample_time : dt (s);  W, V, L, M, model as described above
    """

    M: np.ndarray
    Z: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray

    KIND = "discrete-kalman"

    def __init__(self, model: LinearModel, W: Any, V: Any, dt: float) -> None:
        check.positive("sample time dt", dt, unit="s", error=DesignError)
        C = _output_matrix(model)
        Wm, Vm = check.check_noise(W, V, *C.shape[::-1])
        Ad, Bd = model.discretize(dt)
        check_detectable_stabilizable(Ad, C, Wm, continuous=False)
        P = _solve_riccati(scipy.linalg.solve_discrete_are, Ad, C, Wm, Vm)
        innovation_cov = C @ P @ C.T + Vm
        M = np.linalg.solve(innovation_cov, C @ P).T
        L = Ad @ M
        _check_residual([Ad @ P @ Ad.T, -P, -L @ innovation_cov @ L.T, Wm])
        Z = P - M @ innovation_cov @ M.T
        poles = _stable_poles(Ad - L @ C, continuous=False)
        freeze_fields(
            self,
            model=model,
            W=Wm,
            V=Vm,
            L=L,
            P=P,
            poles=poles,
            sample_time=float(dt),
            M=M,
            Z=(Z + Z.T) / 2,
            Ad=Ad,
            Bd=Bd,
        )

    def update(self, xhat_pred: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Measurement update xhat[k|k] = xhat[k|k-1] + M (y[k] - C xhat[k|k-1]).

        xhat_pred (n,) or (k, n);  y (p,) or (k, p). Returns the shape of ``xhat_pred``.
        """
        xhat_pred = np.asarray(xhat_pred, dtype=float)
        return xhat_pred + (np.asarray(y, dtype=float) - xhat_pred @ self.model.C.T) @ self.M.T

    def predict(self, xhat_filt: np.ndarray, u: np.ndarray | float) -> np.ndarray:
        """Time update xhat[k+1|k] = x_eq + Ad (xhat[k|k] - x_eq) + Bd (u[k] - u_eq).

        xhat_filt (n,) or (k, n);  u : the force held over the step (after saturation), N,
        scalar or (k,). Returns the shape of ``xhat_filt``.
        """
        dx = np.asarray(xhat_filt, dtype=float) - self.model.x_eq
        du = np.asarray(u, dtype=float) - self.model.u_eq
        return self.model.x_eq + dx @ self.Ad.T + du[..., None] * self.Bd[:, 0]

    def describe(self) -> dict[str, Any]:
        """JSON-ready summary: the filter's entries and its innovation gain ``M`` (n, p)."""
        return {**super().describe(), "M": self.M.tolist()}


Estimator = KalmanFilter | DiscreteKalmanFilter  # and dipcontrol.estimation.ekf.ExtendedKalmanFilter
"""The filters a controller's ``estimator`` may be (also ``ekf.ExtendedKalmanFilter``)."""


def _output_matrix(model: LinearModel) -> np.ndarray:
    if np.any(model.D != 0):
        raise DesignError(
            "the estimators assume y = C x; this model has a nonzero D (feed-through from u to y)"
        )
    return model.C


def _solve_riccati(solver: Any, A: np.ndarray, C: np.ndarray, W: np.ndarray, V: np.ndarray) -> np.ndarray:
    """P of the filter Riccati equation: SciPy's control solver on the dual (A', C', W, V).

    P scales with W and V together; solving at max |V| = 1 keeps SciPy's Hamiltonian (or
    symplectic) pencil well scaled for the tiny SI variances of real sensors (1e-11 m^2).
    """
    scale = np.abs(V).max()
    try:
        return scale * solver(A.T, C.T, W / scale, V / scale)
    except (np.linalg.LinAlgError, ValueError) as exc:
        reason = str(exc).splitlines()[0]
        raise DesignError(
            f"the filter Riccati equation has no stabilising solution ({reason}); "
            "W is probably too small against V"
        ) from None


def _check_residual(terms: list[np.ndarray]) -> None:
    """Raise DesignError unless the Riccati terms sum to ~0 relative to the largest term."""
    residual = np.abs(sum(terms)).max()
    scale = max(np.abs(t).max() for t in terms)
    if not np.isfinite(residual) or residual > RICCATI_RTOL * scale:
        raise DesignError(
            "the filter Riccati equation has no accurate stabilising solution for "
            "these noise levels (ill-conditioned); rescale W and V"
        )


def _stable_poles(matrix: np.ndarray, continuous: bool) -> np.ndarray:
    """Sorted eigenvalues of the error dynamics; DesignError if the solver's P is not stabilising.

    Near-unobservable modes (tiny W against V) can give a P that meets the residual test
    while its estimator pole sits on the wrong side of the stability boundary.
    """
    poles = sorted_eigenvalues(matrix)
    worst = poles.real.max() if continuous else np.abs(poles).max()
    if worst >= (0.0 if continuous else 1.0):
        measure = "largest real part" if continuous else "largest |z|"
        raise DesignError(
            f"the steady-state filter is not stable ({measure} of its poles "
            f"{worst:.3g}); W is too small against V for an unstable mode"
        )
    return poles


def freeze_fields(obj: Any, **fields: Any) -> None:
    """Set the fields of a frozen dataclass from its custom __init__ (arrays made read-only)."""
    for key, value in fields.items():
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
        object.__setattr__(obj, key, value)
