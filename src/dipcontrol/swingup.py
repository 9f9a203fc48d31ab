"""Swing-up and catch: plan, track with TVLQR, hand off to the balancing LQR, and check robustness.

:func:`swing_up` is the one call behind ``dipcontrol swingup``: it plans with
:func:`dipcontrol.planning.plan_swingup`, designs the tracking controller
(:func:`dipcontrol.tvlqr.tvlqr`, or with ``tracker="nmpc"`` a :class:`dipcontrol.nmpc.NMPC`
tracking the plan under the same limits as hard constraints) and simulates the closed loop on
the nonlinear plant (DOP853, or the sampled rig loop with :class:`~dipcontrol.sim.RigEffects`),
saturated at ``u_max``, on the track ``|x| <= x_max``, with no fall angle (the swing passes
through the bottom).

:func:`robustness_cases` runs the issue's ten perturbations with the controller designed on the
nominal plant and the simulated plant (or loop) perturbed; a case succeeds when the run ends
"stabilized" at the plan's end state and never leaves the track.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from dipcontrol.contract import Controller
from dipcontrol.controllers import TimeVaryingFeedback
from dipcontrol.errors import ConfigError
from dipcontrol.model import DoublePendulumCart
from dipcontrol.nmpc import NMPC
from dipcontrol.params import Params
from dipcontrol.planning import Plan, plan_swingup
from dipcontrol.sim import RigEffects, simulate
from dipcontrol.sim.trajectory import Trajectory


@dataclass(frozen=True, eq=False)
class SwingUp:
    """A planned, tracked and simulated swing-up.

    Attributes: ``plan`` (:class:`~dipcontrol.planning.Plan`), ``controller`` (the TVLQR
    :class:`~dipcontrol.controllers.TimeVaryingFeedback` or the :class:`~dipcontrol.nmpc.NMPC`
    tracking the plan), ``trajectory`` (the closed loop),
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
        """First time (s) from which the run stays within 1 cm / 0.5 deg... of the end state
        (the "stabilized" bands of :mod:`dipcontrol.metrics`); NaN if it never does."""
        from dipcontrol.metrics import ANGLE_TOL, CART_TOL

        traj = self.trajectory
        err = traj.x - self.plan.x_goal
        inside = (np.abs(err[:, 0]) <= CART_TOL) & (np.abs(err[:, [2, 4]]).max(axis=1) <= ANGLE_TOL)
        if not inside[-1]:
            return float("nan")
        outside = np.flatnonzero(~inside)
        return float(traj.t[0] if outside.size == 0 else traj.t[outside[-1] + 1])

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``dipcontrol swingup --json``."""
        traj = self.trajectory
        return {"plan": self.plan.to_dict(), "status": traj.status, "t_caught": self.t_caught,
                "max_abs_u": float(np.abs(traj.u).max()), "max_abs_x": float(np.abs(traj.x[:, 0]).max()),
                "final_state": traj.x[-1].tolist(), "tracker": self.controller.describe(),
                "seconds": self.seconds}


def swing_up(params: Params | None = None, x0: Any = "down-down", u_max: float = 20.0,
             x_max: float | None = 0.5, T: float | None = None, t_final: float | None = None,
             effects: RigEffects | None = None, Q: Any = None, R: Any = None,
             tracker: str = "tvlqr", nmpc_options: dict[str, Any] | None = None,
             **plan_options: Any) -> SwingUp:
    """Plan, track and simulate a swing-up (see the module docstring).

    ``t_final`` default ``T + 3`` s; other keywords go to :func:`~dipcontrol.planning.plan_swingup`
    (``N``, ``starts``, ``seed``, ``u_margin``, ``x_margin``, ...) and ``Q``, ``R`` to the tracker.
    ``tracker``: "tvlqr" or "nmpc" (``nmpc_options`` go to :class:`~dipcontrol.nmpc.NMPC`; its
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
        ctrl: Controller = NMPC(params, plan=plan, u_max=u_max, x_max=x_max, name="swingup-nmpc",
                                **options)
    else:
        ctrl = plan.controller(Q=Q, R=R)
    traj = plan.simulate(t_final=t_final, controller=ctrl, effects=effects)
    return SwingUp(plan, ctrl, traj, time.perf_counter() - clock)


def _scaled(p: Params, **factors: float) -> Params:
    return dataclasses.replace(p, **{k: getattr(p, k) * f for k, f in factors.items()})


def robustness_case_list(params: Params) -> list[tuple[str, Params, np.ndarray, RigEffects | None]]:
    """The ten cases: (name, simulated plant, initial-angle offset (6,), rig effects or None)."""
    zero = np.zeros(6)
    tilt = np.array([0, 0, 0.05, 0, 0.05, 0])
    sampled = RigEffects(sample_time=0.005)
    return [
        ("masses +20%", _scaled(params, M=1.2, m1=1.2, m2=1.2), zero, None),
        ("masses -20%", _scaled(params, M=0.8, m1=0.8, m2=0.8), zero, None),
        ("lengths +10%", _scaled(params, L1=1.1, L2=1.1, l1=1.1, l2=1.1), zero, None),
        ("J x2", _scaled(params, J1=2.0, J2=2.0), zero, None),
        ("initial angles +0.05 rad", params, tilt, None),
        ("5 ms sampling", params, zero, sampled),
        ("delay 5 ms", params, zero, RigEffects(sample_time=0.005, delay=0.005)),
        ("delay 10 ms", params, zero, RigEffects(sample_time=0.005, delay=0.010)),
        ("delay 20 ms", params, zero, RigEffects(sample_time=0.005, delay=0.020)),
        ("sensor noise 0.1 mm, 1 mrad", params, zero,
         RigEffects(sample_time=0.005, noise_std=(1e-4, 1e-3, 1e-3), seed=0)),
    ]


def robustness_cases(plan: Plan, controller: TimeVaryingFeedback | None = None,
                     t_final: float | None = None) -> list[dict[str, Any]]:
    """Run the ten perturbations (controller designed on the plan's plant); one dict per case.

    Each: ``case``, ``status``, ``success`` (stabilized at the plan's end, on the track),
    ``max_abs_u`` (N), ``max_abs_x`` (m).
    """
    ctrl = controller if controller is not None else plan.controller()
    t_final = plan.T + 3.0 if t_final is None else t_final
    rows = []
    for name, params, dx0, effects in robustness_case_list(plan.params):
        run = simulate(DoublePendulumCart(params), ctrl, plan.x0 + dx0, t_final, u_max=plan.u_max,
                       x_max=plan.x_max, fall_angle=None, effects=effects)
        rows.append({"case": name, "status": run.status, "success": run.status == "stabilized",
                     "max_abs_u": float(np.abs(run.u).max()),
                     "max_abs_x": float(np.abs(run.x[:, 0]).max())})
    return rows
