"""dipcontrol: model, simulate and balance a double inverted pendulum on a cart.

The short public surface: the model (:class:`DoublePendulumCart`, :class:`Params`,
:class:`LinearModel`), the controllers (:class:`LQR`, :class:`DLQR`, :class:`PolePlacement`,
:class:`StateFeedback`, :class:`TimeVaryingFeedback`, the :class:`Controller` contract), the
simulation (:func:`simulate`, :class:`Trajectory`, :class:`RigEffects`), the step metrics
(:func:`step_info`, :class:`StepInfo`), the scenario files (:class:`Scenario`) and the errors.

The model layer is imported eagerly (NumPy only); controllers, simulation and metrics are loaded
on first use, so that ``import dipcontrol`` stays fast.

The subpackages form layers, bottom first: the base modules (``errors``, ``validation``,
``formats``, ``lazy``, ``blas``); ``model``; ``control`` and ``estimation``; ``sim``;
``planning``, ``analysis`` and ``tuning``; ``interop``, ``viz`` and ``io``; ``workflows``;
``cli``. A module imports its own layer and the layers below it, never a layer above
(``tests/project/test_architecture.py`` checks it).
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
