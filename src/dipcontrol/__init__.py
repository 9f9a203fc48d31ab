"""dipcontrol: model, simulate and balance a double inverted pendulum on a cart.

The model layer is imported eagerly (NumPy only); controllers, simulation and metrics are loaded
on first use, so that ``import dipcontrol`` stays fast.
"""

from __future__ import annotations

import importlib
from typing import Any

from dipcontrol.errors import ConfigError, DipcontrolError, ParameterError
from dipcontrol.linear import LinearModel
from dipcontrol.model import DoublePendulumCart
from dipcontrol.params import Params

__version__ = "0.1.0"

_LAZY = {
    "LQR": "dipcontrol.controllers",
    "DLQR": "dipcontrol.controllers",
    "PolePlacement": "dipcontrol.controllers",
    "StateFeedback": "dipcontrol.controllers",
    "TimeVaryingFeedback": "dipcontrol.controllers",
    "Controller": "dipcontrol.contract",
    "simulate": "dipcontrol.sim",
    "Trajectory": "dipcontrol.sim",
    "RigEffects": "dipcontrol.sim",
    "step_info": "dipcontrol.metrics",
    "StepInfo": "dipcontrol.metrics",
    "Scenario": "dipcontrol.scenario",
}

__all__ = [
    "ConfigError",
    "DipcontrolError",
    "DoublePendulumCart",
    "LinearModel",
    "ParameterError",
    "Params",
    "__version__",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'dipcontrol' has no attribute {name!r}")
