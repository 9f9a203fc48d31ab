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
``with_setpoint(x_ref)``
    The same design tracking another set-point (6,).
``describe()``
    A JSON-ready dict with at least ``type`` and ``name``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from dipcontrol.estimation.kalman import Estimator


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

    def with_setpoint(self, x_ref: Any) -> Controller: ...

    def describe(self) -> dict[str, Any]: ...
