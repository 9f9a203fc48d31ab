"""Named controllers (every row of the seeds) and the paper's printed results.

``controller_preset(name, model)`` designs a controller on a linear model; ``PAPER_RESULTS`` holds
Habib & Ayankoso's Tables III-V as printed (rise time Tr, settling time Ts, peak amplitude P.A and
steady-state error per signal), for side-by-side comparison, never as targets.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dipcontrol.controllers import LQR, PolePlacement, StateFeedback
from dipcontrol.errors import ConfigError
from dipcontrol.linear import LinearModel

#: The paper's initial state x0 = [0; 0; 5 pi/180; 0; 5 pi/180; 0] and cart set-point (m).
PAPER_X0 = np.array([0.0, 0.0, np.deg2rad(5.0), 0.0, np.deg2rad(5.0), 0.0])
PAPER_SETPOINT = 0.1

#: e^2 of the paper's eq. (30): cart error, theta1 and theta2 (rad) with unit weights (the
#: diagonal of W in ``itse = int t e' W e dt``).
PAPER_ERROR_WEIGHT = np.array([1.0, 0.0, 1.0, 0.0, 1.0, 0.0])
PAPER_ERROR_WEIGHT.setflags(write=False)


def paper_setpoint() -> np.ndarray:
    """The paper's set-point state ``[0.1, 0, 0, 0, 0, 0]`` (m, rad)."""
    return np.array([PAPER_SETPOINT, 0.0, 0.0, 0.0, 0.0, 0.0])


#: The paper's pole-placement design: 4.6 % overshoot and 1 s settling, separation factor 2.
PAPER_POLES = [-4 + 4.08j, -4 - 4.08j, -8, -8, -8, -8]

_LQR_WEIGHTS: dict[str, tuple[list[float], float, str]] = {
    "report": (
        [10, 1, 100, 50, 1000, 1000],
        0.01,
        "course report: Q = diag(10,1,100,50,1000,1000), R = 0.01",
    ),
    "paper-q1": ([1, 1, 1, 1, 1, 1], 1.0, "paper Table IV Q1 = I, R = 1"),
    "paper-q2": ([1e4, 1, 1, 1, 1, 1], 1.0, "paper Table IV Q2 = diag(1e4,1,1,1,1,1), R = 1"),
    "paper-q3": ([1e4, 1, 1e-3, 1, 1e-3, 1], 1.0, "paper Table IV Q3 = diag(1e4,1,1e-3,1,1e-3,1), R = 1"),
    "paper-q4": ([1e4, 1, 1, 1, 1, 1], 0.01, "paper Table IV Q4 = diag(1e4,1,1,1,1,1), R = 0.01"),
    "paper-ga": (
        [6058.7, 1, 3531.4, 1, 6071.6, 1],
        0.034,
        "paper Table V GA: Q = diag(6058.7,1,3531.4,1,6071.6,1), R = 0.034",
    ),
    "paper-pso": ([1e4, 1, 1, 1, 9060, 1], 0.001, "paper Table V PSO: Q = diag(1e4,1,1,1,9060,1), R = 0.001"),
}

CONTROLLER_PRESETS: dict[str, str] = {
    "report": _LQR_WEIGHTS["report"][2],
    "paper-poles": "paper Table III: Ackermann, poles -4 +- 4.08j, -8 (x4)",
    **{k: v[2] for k, v in _LQR_WEIGHTS.items() if k != "report"},
}

#: Controllers of the paper's Tables III-V, in table order.
PAPER_CONTROLLERS = ("paper-poles", "paper-q1", "paper-q2", "paper-q3", "paper-q4", "paper-ga", "paper-pso")

SIGNALS = ("cart", "theta1", "theta2")

#: Start of the name of a controller taken from a Pareto front (``dipcontrol tune --method
#: nsga2``), e.g. "pareto point 3 of 41, pick knee, objectives settling,peak_force"; the
#: report recognises it.
FRONT_POINT_PREFIX = "pareto point "


def controller_preset(name: str, model: LinearModel, x_ref: Any = None) -> StateFeedback:
    """Design the named controller (see ``CONTROLLER_PRESETS``) on ``model``."""
    if name == "paper-poles":
        return PolePlacement(model, PAPER_POLES, method="acker", x_ref=x_ref, name=name)
    if name in _LQR_WEIGHTS:
        q, r, _ = _LQR_WEIGHTS[name]
        return LQR(model, q, r, x_ref=x_ref, name=name)
    raise ConfigError(f"unknown controller {name!r}; known: {', '.join(CONTROLLER_PRESETS)}")


def _row(tr: float, ts: float, pa: float) -> dict[str, float]:
    return {"rise_time": tr, "settling_time": ts, "peak": pa, "steady_state_error": 0.0}


def _table(cart, theta1, theta2) -> dict[str, dict[str, float]]:
    return {"cart": _row(*cart), "theta1": _row(*theta1), "theta2": _row(*theta2)}


#: Tables III-V as printed (s, m, rad). Table III's first row is labelled "Ts" twice: it is Tr.
PAPER_RESULTS: dict[str, dict[str, dict[str, float]]] = {
    "paper-poles": _table((0.0791, 1.6029, 0.2249), (0.0487, 1.5413, 0.1756), (0.1389, 1.7047, 0.0893)),
    "paper-q1": _table((0.2854, 4.9040, 0.4748), (0.2345, 3.4513, 0.1053), (0.3532, 3.5552, 0.0875)),
    "paper-q2": _table((0.0764, 1.5987, 0.2086), (0.0462, 1.7343, 0.1800), (0.1379, 2.0400, 0.0895)),
    "paper-q3": _table((0.0762, 1.545, 0.2109), (0.0448, 1.5887, 0.1799), (0.1348, 1.7495, 0.0895)),
    "paper-q4": _table((0.0554, 1.3215, 0.1643), (0.0295, 1.1461, 0.2680), (0.1102, 1.5191, 0.0941)),
    "paper-ga": _table((0.1367, 2.332, 0.0901), (0.0728, 1.9197, 0.1869), (0.0440, 1.9109, 0.0901)),
    "paper-pso": _table((0.0564, 1.4130, 0.1515), (0.0275, 0.7512, 0.3094), (0.1077, 1.0245, 0.0969)),
}
