"""The controller contract: what every dipcontrol controller offers the simulators.

Every controller (LQR, DLQR, pole placement, a plain gain, LQG, the time-varying feedback of a
swing-up, a model-predictive controller) satisfies :class:`Controller`. The simulators
(:mod:`dipcontrol.sim`), the batch kernel, the runner and the CLI ask these attributes and
nothing else; none of them probes a controller with ``hasattr``.

State order and units everywhere: ``x = [x, xdot, theta1, theta1dot, theta2, theta2dot]``
(m, m/s, rad, rad/s, rad, rad/s), angles from upright, force ``u`` in N.

``u = controller(t, x)``
    The force (N) at time ``t`` (s). ``x`` is the state (6,) -> float, or states (N, 6) ->
    (N,) where the controller is vectorised. For a **state-feedback** controller
    (``estimator is None``) ``x`` is the state the loop measures: the true state, or, on a
    rig with sensor effects, the measured positions with finite-difference velocities. For an
    **output-feedback** controller (``estimator`` is a Kalman filter) the loop runs the
    estimator on the measurements ``y = [x, theta1, theta2]`` and passes its estimate
    ``xhat`` as ``x``: the controller never sees the true state.
``sample_time``
    Controller period (s) of a sampled controller, applied with a zero-order hold; None for a
    continuous-time law.
``x_ref``
    (6,) the set-point the controller drives to (for a time-varying law, where it ends).
``u_eq``
    Feed-forward force at that set-point (N); 0 upright.
``estimator``
    None for state feedback; the filter (``KalmanFilter``, ``DiscreteKalmanFilter`` or
    ``dipcontrol.estimation.ekf.ExtendedKalmanFilter``) of an output-feedback controller, which the loop
    runs: it calls ``estimator.start()`` once per run and runs the filter that returns (a
    steady-state filter returns itself; a filter with memory, a fresh copy), with
    ``update(xhat_pred, y)`` / ``predict(xhat, u)`` at each sample of a discrete filter.
``weights``
    ``(Q (6, 6), R)`` the controller was designed with, the default weights of the run's
    quadratic cost; None when it has none.
``closed_loop_poles(model)``
    The closed-loop poles: the design's own where it has them (LQR and pole placement:
    continuous time; DLQR, LQG of a sampled design and NMPC: the z-plane poles of the design,
    an NMPC's being those of the DLQR it equals near upright with no constraint active), else
    the eigenvalues of ``A - B K`` on the linear ``model`` (a plain gain, the end gain of a
    time-varying law, 0 for an open loop: the poles of A).
``linear_law()``
    The affine law ``u = u_ff(t) - K(t) (x - x_ref(t))`` the controller is, as the keyword
    arguments of :func:`dipcontrol.sim.batch.simulate_batch` (``K``, ``x_ref``, ``u_eq`` for a
    constant gain, ``feedback`` for a time-varying one), or None when it is no such law (an
    estimator in the loop, an optimisation per step, a schedule).
``with_setpoint(x_ref)``
    The same design tracking another set-point (6,).
``describe()``
    A JSON-ready dict with at least ``type`` and ``name``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from dipcontrol.errors import ConfigError

if TYPE_CHECKING:
    from dipcontrol.estimation.kalman import Estimator
    from dipcontrol.model.linear import LinearModel


@runtime_checkable
class Controller(Protocol):
    """A dipcontrol controller (see the module docstring for the meaning of each member)."""

    name: str

    @property
    def sample_time(self) -> float | None: ...

    @property
    def x_ref(self) -> np.ndarray: ...

    @property
    def u_eq(self) -> float: ...

    @property
    def estimator(self) -> Estimator | None: ...

    @property
    def weights(self) -> tuple[np.ndarray, float] | None: ...

    def __call__(self, t: float, x: np.ndarray) -> float | np.ndarray: ...

    def closed_loop_poles(self, model: LinearModel) -> np.ndarray: ...

    def linear_law(self) -> dict[str, Any] | None: ...

    def with_setpoint(self, x_ref: Any) -> Controller: ...

    def describe(self) -> dict[str, Any]: ...


def require_controller(controller: Any, hint: str = "") -> Controller:
    """``controller`` itself if it follows :class:`Controller`, else one ConfigError line.

    ``hint`` (optional) ends the message with what to do instead.
    """
    if not isinstance(controller, Controller):
        raise ConfigError(
            f"controller {type(controller).__name__} does not follow the controller contract "
            f"(dipcontrol.control.contract.Controller){'; ' + hint if hint else ''}"
        )
    return controller
