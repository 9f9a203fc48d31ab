"""Swing-up and catch: plan, track with TVLQR (or NMPC), and hand off to the balancing LQR.

:func:`swing_up` is the one call behind ``dipcontrol swingup``: it plans with
:func:`dipcontrol.planning.plan.plan_swingup`, designs the tracking controller
(:func:`dipcontrol.control.tvlqr.tvlqr`, or with ``tracker="nmpc"`` a :class:`dipcontrol.control.nmpc.NMPC`
tracking the plan under the same limits as hard constraints) and simulates the closed loop on
the nonlinear plant (DOP853, or the sampled rig loop with :class:`~dipcontrol.sim.RigEffects`),
saturated at ``u_max``, on the track ``|x| <= x_max``, with no fall angle (the swing passes
through the bottom).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from dipcontrol.control.contract import Controller
from dipcontrol.control.nmpc import NMPC
from dipcontrol.errors import ConfigError
from dipcontrol.model.params import Params
from dipcontrol.planning.plan import Plan, plan_swingup
from dipcontrol.sim import RigEffects
from dipcontrol.sim.trajectory import Trajectory


@dataclass(frozen=True, eq=False)
class SwingUp:
    """A planned, tracked and simulated swing-up.

    Attributes: ``plan`` (:class:`~dipcontrol.planning.plan.Plan`), ``controller`` (the TVLQR
    :class:`~dipcontrol.control.time_varying.TimeVaryingFeedback` or the
    :class:`~dipcontrol.control.nmpc.NMPC` tracking the plan), ``trajectory`` (the closed loop),
    ``seconds`` (wall time of plan + design + simulation, s).
    """

    plan: Plan
    controller: Controller
    trajectory: Trajectory
    seconds: float

    @property
    def status(self) -> str:
        return self.trajectory.status

    @property
    def t_caught(self) -> float:
        """Time (s) the run enters, for good, the "stabilized" bands of :mod:`dipcontrol.analysis.metrics`
        (1 cm, 0.5 deg) about the plan's end state: the band settling time of those bands,
        interpolated; NaN if it ends outside them."""
        from dipcontrol.sim.outcome import ANGLE_TOL, CART_TOL, band_settling_times

        traj = self.trajectory
        bands = np.array([CART_TOL, np.inf, ANGLE_TOL, np.inf, ANGLE_TOL, np.inf])
        end_error = np.abs(traj.x[-1] - self.plan.x_goal)
        if np.any(end_error > bands):
            return float("nan")
        return float(band_settling_times(traj.t, traj.x, self.plan.x_goal, bands).max())

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``dipcontrol swingup --json``."""
        traj = self.trajectory
        return {
            "plan": self.plan.to_dict(),
            "status": traj.status,
            "t_caught": self.t_caught,
            "max_abs_u": float(np.abs(traj.u).max()),
            "max_abs_x": float(np.abs(traj.x[:, 0]).max()),
            "final_state": traj.x[-1].tolist(),
            "tracker": self.controller.describe(),
            "seconds": self.seconds,
        }


def swing_up(
    params: Params | None = None,
    x0: Any = "down-down",
    u_max: float = 20.0,
    x_max: float | None = 0.5,
    T: float | None = None,
    t_final: float | None = None,
    effects: RigEffects | None = None,
    Q: Any = None,
    R: Any = None,
    tracker: str = "tvlqr",
    nmpc_options: dict[str, Any] | None = None,
    **plan_options: Any,
) -> SwingUp:
    """Plan, track and simulate a swing-up (see the module docstring).

    ``t_final`` default ``T + 3`` s; other keywords go to :func:`~dipcontrol.planning.plan.plan_swingup`
    (``N``, ``starts``, ``seed``, ``u_margin``, ``x_margin``, ...) and ``Q``, ``R`` to the tracker.
    ``tracker``: "tvlqr" or "nmpc" (``nmpc_options`` go to :class:`~dipcontrol.control.nmpc.NMPC`; its
    period is the rig's ``sample_time`` when ``effects`` give one, else its own 20 ms).
    """
    if tracker not in ("tvlqr", "nmpc"):
        raise ConfigError(f"unknown tracker {tracker!r}; use tvlqr or nmpc")
    clock = time.perf_counter()
    params = params if params is not None else Params()
    plan = plan_swingup(params, x0=x0, u_max=u_max, x_max=x_max, T=T, **plan_options)
    if tracker == "nmpc":
        options = {"Q": Q, "R": R, **(nmpc_options or {})}
        if effects is not None and effects.sample_time is not None:
            options.setdefault("sample_time", effects.sample_time)
        ctrl: Controller = NMPC(params, plan=plan, u_max=u_max, x_max=x_max, name="swingup-nmpc", **options)
    else:
        ctrl = plan.controller(Q=Q, R=R)
    traj = plan.simulate(t_final=t_final, controller=ctrl, effects=effects)
    return SwingUp(plan, ctrl, traj, time.perf_counter() - clock)
