"""Controllers behind one contract.

- :mod:`.contract` -- :class:`Controller`, what every controller offers the simulators;
- :mod:`.state_feedback` -- :class:`LQR`, :class:`DLQR`, :class:`PolePlacement`, a plain gain;
- :mod:`.time_varying` -- :class:`TimeVaryingFeedback` (a tracked plan) and :class:`OpenLoop`;
- :mod:`.tvlqr` -- the time-varying LQR along a plan;
- :mod:`.nmpc` -- the real-time nonlinear MPC (CasADi, imported on use), its settings
  :mod:`.nmpc_config` and its numerical pieces :mod:`.nmpc_solvers`;
- :mod:`.presets` -- the seeds' named controllers and the paper's test condition.
"""

from dipcontrol.control.contract import Controller
from dipcontrol.control.state_feedback import DLQR, LQR, PolePlacement, StateFeedback
from dipcontrol.control.time_varying import OpenLoop, TimeVaryingFeedback
from dipcontrol.errors import DesignError
from dipcontrol.lazy import lazy_exports

__getattr__ = lazy_exports(
    __name__,
    {
        "NMPC": "dipcontrol.control.nmpc",
        "NMPCConfig": "dipcontrol.control.nmpc_config",
        "controller_preset": "dipcontrol.control.presets",
        "CONTROLLER_PRESETS": "dipcontrol.control.presets",
    },
)

__all__ = [
    "CONTROLLER_PRESETS",
    "DLQR",
    "LQR",
    "NMPC",
    "Controller",
    "DesignError",
    "NMPCConfig",
    "OpenLoop",
    "PolePlacement",
    "StateFeedback",
    "TimeVaryingFeedback",
    "controller_preset",
]
