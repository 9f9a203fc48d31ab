"""The controller contract: what every dipcontrol controller offers the simulators.

Every controller (LQR, DLQR, pole placement, a plain gain, LQG, the time-varying feedback of a
swing-up, a model-predictive controller) satisfies :class:`Controller`; its members are
documented there.

Who asks what, today:

- The simulators (:func:`dipcontrol.simulate` and the loops in :mod:`dipcontrol.sim`) check a
  controller with :func:`require_controller` and then use only the contract's members
  (``sample_time``, ``x_ref``, ``u_eq``, ``estimator``, ``weights``, ``linear_law``,
  ``with_setpoint``, ``describe`` and the call); none of them probes a controller with
  ``hasattr``.
- The batch kernel (:func:`dipcontrol.sim.batch.simulate_batch`) takes no controller: it takes
  an :class:`AffineLaw` (``K``, ``x_ref``, ``u_eq``, or a ``TimeVaryingFeedback``), which its
  callers get from :meth:`Controller.linear_law`.
- The runner (:mod:`dipcontrol.workflows.run`) asks ``closed_loop_poles`` and ``describe``.
- Two places look past the contract: :func:`dipcontrol.workflows.analysis.analyze` sends an
  :class:`~dipcontrol.control.nmpc.NMPC` (by ``isinstance``) to its own region-of-attraction
  path, and the summary that ``dipcontrol run`` prints shows the gain ``K`` of a controller
  that reports no solve times.

State order and units everywhere: ``x = [x, xdot, theta1, theta1dot, ..., thetaN, thetaNdot]``
(m, m/s, rad, rad/s, ...), n = 2 N + 2 entries for N links (6 for the double), angles from
upright, force ``u`` in N; the measured outputs are ``y = [x, theta1, ..., thetaN]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from dipcontrol.errors import ConfigError

if TYPE_CHECKING:
    from dipcontrol.control.time_varying import TimeVaryingFeedback
    from dipcontrol.estimation.kalman import Estimator
    from dipcontrol.model.linear import LinearModel


@dataclass(frozen=True, eq=False)
class AffineLaw:
    """An affine state-feedback law, constant ``u = u_eq - K (x - x_ref)`` or time-varying.

    Parameters
    ----------
    K : ndarray, shape (n,), (m, n) or (m, 1, n), optional
        The constant law's gain, one shared or one per batch row (N per state unit); None with
        ``feedback``.
    x_ref : ndarray, shape (n,) or (m, n), optional
        Its set-point; default zeros.
    u_eq : float or ndarray, shape (m,), optional
        Its feed-forward force (N); default 0.
    feedback : TimeVaryingFeedback, optional
        A time-varying law ``u = u_ff(t) - K(t) (x - x_ref(t))`` instead of the three above.
    """

    K: Any = None
    x_ref: Any = None
    u_eq: Any = None
    feedback: TimeVaryingFeedback | None = None


@runtime_checkable
class Controller(Protocol):
    """A dipcontrol controller: a state-feedback or output-feedback law ``u = controller(t, x)``.

    Attributes
    ----------
    name : str
        A label for tables, plots and ``describe()``.
    sample_time : float or None
        Controller period (s) of a sampled controller, applied with a zero-order hold; None
        for a continuous-time law.
    x_ref : ndarray, shape (n,)
        The set-point the controller drives to (for a time-varying law, where it ends).
    u_eq : float
        Feed-forward force at that set-point (N); 0 upright.
    estimator : Estimator or None
        None for state feedback; the filter (``KalmanFilter``, ``DiscreteKalmanFilter`` or
        ``ExtendedKalmanFilter``) of an output-feedback controller, which the loop runs: it
        calls ``estimator.start()`` once per run and runs the filter that returns (a
        steady-state filter returns itself; a filter with memory, a fresh copy), with
        ``update(xhat_pred, y)`` / ``predict(xhat, u)`` at each sample of a discrete filter.
    weights : tuple of (ndarray, float) or None
        ``(Q, R)``, ``Q`` of shape (n, n), the controller was designed with: the default
        weights of the run's quadratic cost; None when it has none.

    Notes
    -----
    ``controller(t, x)`` returns the force (N) at time ``t`` (s). ``x`` is the state (n,),
    giving a float, or states (k, n), giving (k,), where the controller is vectorised. For a
    state-feedback controller (``estimator is None``) ``x`` is the state the loop measures: the
    true state, or, on a rig with sensor effects, the measured positions with
    finite-difference velocities. For an output-feedback controller (``estimator`` is a
    Kalman filter) the loop runs the estimator on the measurements ``y = [x, theta1, ..., thetaN]``
    and passes its estimate ``xhat`` as ``x``: the controller never sees the true state.
    """

    name: str

    @property
    def sample_time(self) -> float | None:
        """Controller period (s) of a sampled law; None for a continuous-time law."""
        ...

    @property
    def x_ref(self) -> np.ndarray:
        """The set-point (n,) the controller drives to (a time-varying law: where it ends)."""
        ...

    @property
    def u_eq(self) -> float:
        """Feed-forward force (N) at the set-point; 0 upright."""
        ...

    @property
    def estimator(self) -> Estimator | None:
        """None for state feedback; else the filter the loop runs on the measurements."""
        ...

    @property
    def weights(self) -> tuple[np.ndarray, float] | None:
        """``(Q (n, n), R)`` of the design, or None when it has none."""
        ...

    def __call__(self, t: float, x: np.ndarray) -> float | np.ndarray: ...

    def closed_loop_poles(self, model: LinearModel) -> np.ndarray:
        """The closed-loop poles of the design on ``model``.

        Parameters
        ----------
        model : LinearModel
            The linearisation to evaluate ``A - B K`` on, where the design has no poles of
            its own.

        Returns
        -------
        ndarray of complex
            The design's own poles where it has them (LQR and pole placement: continuous
            time; DLQR, LQG of a sampled design and NMPC: the z-plane poles of the design, an
            NMPC's being those of the DLQR it equals near upright with no constraint active),
            else the eigenvalues of ``A - B K`` on ``model`` (a plain gain, the end gain of a
            time-varying law; 0 for an open loop: the poles of ``A``).
        """
        ...

    def linear_law(self) -> AffineLaw | None:
        """The affine law ``u = u_ff(t) - K(t) (x - x_ref(t))`` the controller is, if any.

        Returns
        -------
        AffineLaw or None
            The law :func:`dipcontrol.sim.batch.simulate_batch` runs (``K``, ``x_ref``, ``u_eq``
            for a constant gain, ``feedback`` for a time-varying one), or None when the
            controller is no such law (an estimator in the loop, an optimisation per step, a
            schedule).
        """
        ...

    def with_setpoint(self, x_ref: Any) -> Controller:
        """The same design tracking another set-point ``x_ref`` (n,)."""
        ...

    def describe(self) -> dict[str, Any]:
        """A JSON-ready dict with at least ``type`` and ``name``."""
        ...


def require_controller(controller: Any, hint: str = "") -> Controller:
    """Check that ``controller`` follows :class:`Controller` and return it.

    Parameters
    ----------
    controller : object
        The object to check.
    hint : str, optional
        What to do instead; it ends the error message when given.

    Returns
    -------
    Controller
        ``controller`` itself.

    Raises
    ------
    ConfigError
        One line naming the type, when ``controller`` does not follow the contract.
    """
    if not isinstance(controller, Controller):
        raise ConfigError(
            f"controller {type(controller).__name__} does not follow the controller contract "
            f"(dipcontrol.control.contract.Controller){'; ' + hint if hint else ''}"
        )
    return controller
