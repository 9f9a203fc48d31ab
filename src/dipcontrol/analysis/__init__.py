"""What a run or a controller is worth.

- :mod:`.metrics` -- step-response metrics (MATLAB's ``stepinfo``, steady-state error);
- :mod:`.evaluation` -- a run's metrics per signal and the paper's Table II verdicts;
- :mod:`.equal_tilt` -- the largest recovered equal tilt, by bracket and bisection;
- :mod:`.robustness` -- region of attraction and Monte Carlo of a balancing controller;
- :mod:`.swingup_robustness` -- the ten perturbation cases and Monte Carlo of a swing-up;
- :mod:`.paper` -- Habib & Ayankoso's printed tables and the comparison with them.
"""

from dipcontrol.lazy import lazy_exports

__getattr__ = lazy_exports(
    __name__,
    {
        "step_info": "dipcontrol.analysis.metrics",
        "StepInfo": "dipcontrol.analysis.metrics",
        "evaluate": "dipcontrol.analysis.evaluation",
        "max_equal_tilt": "dipcontrol.analysis.equal_tilt",
        "region_of_attraction": "dipcontrol.analysis.robustness",
        "monte_carlo": "dipcontrol.analysis.robustness",
        "robustness_cases": "dipcontrol.analysis.swingup_robustness",
        "monte_carlo_swingup": "dipcontrol.analysis.swingup_robustness",
        "compare_with_paper": "dipcontrol.analysis.paper",
    },
)

__all__ = [
    "StepInfo",
    "compare_with_paper",
    "evaluate",
    "max_equal_tilt",
    "monte_carlo",
    "monte_carlo_swingup",
    "region_of_attraction",
    "robustness_cases",
    "step_info",
]
