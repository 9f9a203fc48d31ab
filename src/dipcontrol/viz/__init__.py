"""Pictures of runs: plots, the animation and the self-contained HTML report (Matplotlib).

- :mod:`.plots` -- states, control, energy, overlays, convergence, ROA, Monte Carlo, fronts;
- :mod:`.animation` -- :class:`Animator` (GIF, MP4, inline HTML) and :func:`animate`;
- :mod:`.report` -- :func:`build_report`, one HTML page per results folder of any kind
  (:mod:`.report_kinds` the pages but the run's, :mod:`.sections` and :mod:`.html` their parts).
"""

from dipcontrol.lazy import lazy_exports

__getattr__ = lazy_exports(
    __name__,
    {
        "plot_states": "dipcontrol.viz.plots",
        "plot_control": "dipcontrol.viz.plots",
        "plot_plan_tracking": "dipcontrol.viz.plots",
        "overlay": "dipcontrol.viz.plots",
        "save_figure": "dipcontrol.viz.plots",
        "Animator": "dipcontrol.viz.animation",
        "animate": "dipcontrol.viz.animation",
        "build_report": "dipcontrol.viz.report",
    },
)

__all__ = [
    "Animator",
    "animate",
    "build_report",
    "overlay",
    "plot_control",
    "plot_plan_tracking",
    "plot_states",
    "save_figure",
]
