"""The paper's Tables III-V side by side with ours, on the linear and the nonlinear plant.

Each controller of the paper is designed on the upright linearisation of the ``habib-ayankoso``
plant and simulated from the paper's initial state with the 0.1 m cart set-point; rise time,
settling time and peak are MATLAB's classic ``stepinfo`` on the recorded signal
(``yfinal = y(end)``; the "stepinfo" settling definition of :mod:`dipcontrol.analysis.metrics`), the
steady-state error the distance of the final value from the target.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dipcontrol.analysis.evaluation import SIGNALS, evaluate
from dipcontrol.control.presets import PAPER_SETPOINT, PAPER_X0, controller_preset
from dipcontrol.model.params import Params
from dipcontrol.model.plant import DoublePendulumCart
from dipcontrol.sim import Trajectory, simulate
from dipcontrol.sim.outcome import SETTLING_DEFINITIONS

METRICS = ("rise_time", "settling_time", "peak", "steady_state_error")
"""The step metrics compared with the paper's tables, in order."""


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


PAPER_CONTROLLERS = ("paper-poles", "paper-q1", "paper-q2", "paper-q3", "paper-q4", "paper-ga", "paper-pso")
"""Controllers of the paper's Tables III-V, in table order."""


def _row(tr: float, ts: float, pa: float) -> dict[str, float]:
    return {"rise_time": tr, "settling_time": ts, "peak": pa, "steady_state_error": 0.0}


def _table(cart, theta1, theta2) -> dict[str, dict[str, float]]:
    return {"cart": _row(*cart), "theta1": _row(*theta1), "theta2": _row(*theta2)}


PAPER_RESULTS: dict[str, dict[str, dict[str, float]]] = {
    "paper-poles": _table((0.0791, 1.6029, 0.2249), (0.0487, 1.5413, 0.1756), (0.1389, 1.7047, 0.0893)),
    "paper-q1": _table((0.2854, 4.9040, 0.4748), (0.2345, 3.4513, 0.1053), (0.3532, 3.5552, 0.0875)),
    "paper-q2": _table((0.0764, 1.5987, 0.2086), (0.0462, 1.7343, 0.1800), (0.1379, 2.0400, 0.0895)),
    "paper-q3": _table((0.0762, 1.545, 0.2109), (0.0448, 1.5887, 0.1799), (0.1348, 1.7495, 0.0895)),
    "paper-q4": _table((0.0554, 1.3215, 0.1643), (0.0295, 1.1461, 0.2680), (0.1102, 1.5191, 0.0941)),
    "paper-ga": _table((0.1367, 2.332, 0.0901), (0.0728, 1.9197, 0.1869), (0.0440, 1.9109, 0.0901)),
    "paper-pso": _table((0.0564, 1.4130, 0.1515), (0.0275, 0.7512, 0.3094), (0.1077, 1.0245, 0.0969)),
}
"""Tables III-V as printed (s, m, rad). Table III's first row is labelled "Ts" twice: it is Tr."""
