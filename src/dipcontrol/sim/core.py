"""``simulate``: one call for every controller, plant and integrator.

The closed loop ``dx/dt = f(x, sat(controller(t, x)))`` runs on the nonlinear plant or a linear
model (same call). The continuous reference path (:mod:`.continuous`, DOP853 with tight
tolerances and terminal events) serves continuous and sampled state feedback; the fixed-step
loop (:mod:`.sampled`) serves RK4 and Euler, the rig effects and output feedback. A fall is a
result: the run stops when an angle leaves ``|theta_i| <= fall_angle``, the cart leaves
``|x| <= x_max`` or the state stops being finite, and the :class:`~.trajectory.Trajectory`
says so in ``status`` (:data:`~.trajectory.STATUSES`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dipcontrol.control.contract import Controller, require_controller
from dipcontrol.errors import ConfigError
from dipcontrol.sim.closed_loop import PAPER_ERROR_WEIGHT, ClosedLoop, Plant
from dipcontrol.sim.continuous import run_continuous
from dipcontrol.sim.rig import RigEffects
from dipcontrol.sim.sampled import METHODS, run_sampled
from dipcontrol.sim.trajectory import Trajectory


def simulate(
    plant: Plant,
    controller: Controller,
    x0: Any,
    t_final: float,
    x_ref: Any = None,
    u_max: float | None = None,
    x_max: float | None = None,
    dt_out: float = 0.01,
    method: str = "dop853",
    dt: float = 1e-3,
    rtol: float = 1e-9,
    atol: float = 1e-11,
    fall_angle: float | None = np.pi / 2,
    cost_weights: tuple[Any, Any] | None = None,
    max_wall_time: float = 20.0,
    error_weight: Any = PAPER_ERROR_WEIGHT,
    effects: RigEffects | None = None,
) -> Trajectory:
    """Simulate the closed loop from ``x0`` for ``t_final`` seconds.

    Parameters
    ----------
    plant : DoublePendulumCart (nonlinear) or LinearModel (same call)
    controller : any :class:`dipcontrol.control.contract.Controller` (``u = controller(t, x)``)
    x0 : (6,) initial state;  x_ref : (6,) set-point (default: the controller's)
    u_max : force limit |u| <= u_max (N);  x_max : track half-length |x| <= x_max (m)
    dt_out : output sample period (s)
    method : "dop853" (default; the fixed-step loop's RK4 when rig effects or an estimator are
        present) | "rk4" | "euler" (fixed steps of at most ``dt``)
    dt : step of the fixed-step loop (s);  rtol, atol : tolerances of DOP853
    fall_angle : |theta_i| beyond which the run "fell" (rad); None disables
    cost_weights : (Q, R) of the quadratic cost (default the controller's ``weights``, else I, 1)
    max_wall_time : wall-clock budget (s); a run that exceeds it ends as "diverged"
    error_weight : (6,) diagonal of W in the ITSE term (default the paper's e^2)
    effects : non-ideal effects of a real rig (sampling, noise, quantisation, delay, actuator lag)
    """
    require_controller(
        controller, "wrap a plain force or schedule in dipcontrol.control.time_varying.OpenLoop"
    )
    if method not in ("dop853", *METHODS):
        raise ConfigError(f"unknown method {method!r}; use dop853, rk4 or euler")
    loop = ClosedLoop.build(
        plant,
        controller,
        x0,
        t_final,
        x_ref=x_ref,
        u_max=u_max,
        x_max=x_max,
        dt_out=dt_out,
        fall_angle=fall_angle,
        cost_weights=cost_weights,
        max_wall_time=max_wall_time,
        error_weight=error_weight,
    )
    effects = effects if effects is not None else RigEffects()
    if method == "dop853" and not effects.active and loop.controller.estimator is None:
        return run_continuous(loop, rtol=rtol, atol=atol)
    return run_sampled(loop, effects, dt=dt, method="rk4" if method == "dop853" else method)
