"""The paper's Tables III-V side by side with ours, on the linear and the nonlinear plant.

Each controller of the paper is designed on the upright linearisation of the ``habib-ayankoso``
plant and simulated from the paper's initial state with the 0.1 m cart set-point; rise time,
settling time and peak are MATLAB's classic ``stepinfo`` on the recorded signal
(``yfinal = y(end)``; the "stepinfo" settling definition of :mod:`dipcontrol.metrics`), the
steady-state error the distance of the final value from the target.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dipcontrol.metrics import SETTLING_DEFINITIONS
from dipcontrol.model import DoublePendulumCart
from dipcontrol.params import Params
from dipcontrol.performance import SIGNALS, evaluate
from dipcontrol.presets import PAPER_CONTROLLERS, PAPER_RESULTS, PAPER_SETPOINT, PAPER_X0, controller_preset
from dipcontrol.sim import Trajectory, simulate

METRICS = ("rise_time", "settling_time", "peak", "steady_state_error")


def paper_trajectories(
    t_final: float = 10.0, plant: str = "linear", dt_out: float = 1e-3, params: Params | None = None
) -> dict[str, Trajectory]:
    """Simulated runs of every paper controller (name -> Trajectory)."""
    model = DoublePendulumCart(params or Params.preset("habib-ayankoso"))
    lin = model.linearize()
    target = lin if plant == "linear" else model
    x_ref = np.array([PAPER_SETPOINT, 0, 0, 0, 0, 0])
    return {
        name: simulate(target, controller_preset(name, lin, x_ref=x_ref), PAPER_X0, t_final, dt_out=dt_out)
        for name in PAPER_CONTROLLERS
    }


def compare_with_paper(
    t_final: float = 10.0,
    plants: tuple[str, ...] = ("linear", "nonlinear"),
    dt_out: float = 1e-3,
    runs: dict[str, dict[str, Trajectory]] | None = None,
) -> list[dict[str, Any]]:
    """Rows ``{controller, signal, plant, status, rise_time, ..., paper, relative_difference}``.

    ``runs`` (plant -> controller -> Trajectory, from :func:`paper_trajectories`) avoids
    simulating again when the caller has the trajectories already.
    """
    rows = []
    for plant in plants:
        trajs = runs[plant] if runs is not None else paper_trajectories(t_final, plant, dt_out)
        for name, traj in trajs.items():
            metrics = evaluate(traj)
            for signal in SIGNALS:
                ours = metrics["signals"][signal]
                paper = PAPER_RESULTS[name][signal]
                rel = {
                    k: (ours[k] - paper[k]) / abs(paper[k])
                    if paper[k] and ours[k] is not None and np.isfinite(ours[k])
                    else None
                    for k in METRICS
                }
                rows.append(
                    {
                        "controller": name,
                        "signal": signal,
                        "plant": plant,
                        "status": traj.status,
                        **{k: ours[k] for k in METRICS},
                        "settling_definition": SETTLING_DEFINITIONS["stepinfo"],
                        "paper": dict(paper),
                        "relative_difference": rel,
                    }
                )
    return rows
