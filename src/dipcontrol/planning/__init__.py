"""Swing-up planning: a direct-collocation transcription solved with CasADi and IPOPT.

:func:`plan_swingup` returns a :class:`Plan` (states, forces, the solver's statistics), which
simulates itself open-loop or tracked by its TVLQR.
"""

from dipcontrol.lazy import lazy_exports

__getattr__ = lazy_exports(
    __name__,
    {
        "plan_swingup": "dipcontrol.planning.plan",
        "Plan": "dipcontrol.planning.plan",
        "PlanningError": "dipcontrol.planning.plan",
    },
)

__all__ = ["Plan", "PlanningError", "plan_swingup"]
