"""Named controllers (every row of the seeds) and the paper's test condition.

``controller_preset(name, model)`` designs a named controller on a linear model;
``PAPER_X0`` and ``PAPER_SETPOINT`` are the initial state and cart set-point of Habib & Ayankoso.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dipcontrol.control.state_feedback import LQR, PolePlacement, StateFeedback
from dipcontrol.errors import ConfigError
from dipcontrol.model.linear import LinearModel

PAPER_X0 = np.array([0.0, 0.0, np.deg2rad(5.0), 0.0, np.deg2rad(5.0), 0.0])
"""The paper's initial state x0 = [0; 0; 5 pi/180; 0; 5 pi/180; 0] and cart set-point (m)."""
PAPER_SETPOINT = 0.1
"""The paper's cart set-point, m."""


def paper_setpoint() -> np.ndarray:
    """The paper's set-point state ``[0.1, 0, 0, 0, 0, 0]`` (m, rad)."""
    return np.array([PAPER_SETPOINT, 0.0, 0.0, 0.0, 0.0, 0.0])


PAPER_POLES = [-4 + 4.08j, -4 - 4.08j, -8, -8, -8, -8]
"""The paper's pole-placement design: 4.6 % overshoot and 1 s settling, separation factor 2."""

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
"""Controller preset name to its one-line description."""


def controller_preset(name: str, model: LinearModel, x_ref: Any = None) -> StateFeedback:
    """Design the named controller (see ``CONTROLLER_PRESETS``) on ``model``."""
    if name == "paper-poles":
        return PolePlacement(model, PAPER_POLES, method="acker", x_ref=x_ref, name=name)
    if name in _LQR_WEIGHTS:
        q, r, _ = _LQR_WEIGHTS[name]
        return LQR(model, q, r, x_ref=x_ref, name=name)
    raise ConfigError(f"unknown controller {name!r}; known: {', '.join(CONTROLLER_PRESETS)}")
