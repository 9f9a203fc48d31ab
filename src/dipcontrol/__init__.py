"""dipcontrol: model, simulate and balance a double inverted pendulum on a cart.

The model layer is imported eagerly (NumPy only); controllers, simulation and metrics are loaded
on first use, so that ``import dipcontrol`` stays fast.
"""

from __future__ import annotations

from dipcontrol import _deprecated
from dipcontrol.errors import ConfigError, DipcontrolError, ParameterError
from dipcontrol.lazy import lazy_exports
from dipcontrol.model import DoublePendulumCart, LinearModel, Params

__version__ = "0.1.0"

_LAZY = {
    "LQR": "dipcontrol.control.state_feedback",
    "DLQR": "dipcontrol.control.state_feedback",
    "PolePlacement": "dipcontrol.control.state_feedback",
    "StateFeedback": "dipcontrol.control.state_feedback",
    "TimeVaryingFeedback": "dipcontrol.control.time_varying",
    "Controller": "dipcontrol.control.contract",
    "simulate": "dipcontrol.sim",
    "Trajectory": "dipcontrol.sim",
    "RigEffects": "dipcontrol.sim",
    "step_info": "dipcontrol.analysis.metrics",
    "StepInfo": "dipcontrol.analysis.metrics",
    "Scenario": "dipcontrol.io.scenario",
}

__getattr__ = lazy_exports(__name__, _LAZY)

_deprecated.install()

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
