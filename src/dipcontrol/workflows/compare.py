"""The paper's Tables III-V beside our numbers, and their overlay figures (``dipcontrol compare``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dipcontrol.analysis.paper import compare_with_paper, paper_trajectories
from dipcontrol.errors import ConfigError
from dipcontrol.io.results import check_out_dir, write_results

__all__ = ["Comparison", "compare_paper", "write_overlays"]

PLANTS = ("linear", "nonlinear")
"""The plants every paper controller is simulated on."""


@dataclass(frozen=True, eq=False)
class Comparison:
    """The rows of :func:`dipcontrol.analysis.paper.compare_with_paper` and the figure files
    written (``files``, names in ``out_dir``; none without a folder)."""

    rows: list[dict[str, Any]]
    files: list[str]
    out_dir: Path | None


def write_overlays(out_dir: Path, runs: dict, formats: tuple[str, ...]) -> list[str]:
    """One figure per signal with every paper controller, for each plant (file names)."""
    from dipcontrol.viz.plots import overlay, save_figure

    written = []
    for plant, trajs in runs.items():
        for signal in ("cart", "theta1", "theta2", "u"):
            fig = overlay(trajs, signal)
            fig.suptitle(f"paper controllers, {plant} plant")
            written += [p.name for p in save_figure(fig, out_dir / f"{plant}-{signal}", formats=formats)]
    return written


def compare_paper(
    t_final: float = 10.0,
    out_dir: str | Path | None = None,
    *,
    force: bool = False,
    formats: tuple[str, ...] = ("png",),
) -> Comparison:
    """Simulate every paper controller on both plants for ``t_final`` s, compare with the
    paper's tables and, with ``out_dir``, write the overlay figures there (one writer, all or
    nothing; the folder holds figures only)."""
    if not t_final > 0:
        raise ConfigError(f"--t-final must be > 0, got {t_final}")
    out = check_out_dir(out_dir, force) if out_dir is not None else None
    runs = {plant: paper_trajectories(t_final, plant) for plant in PLANTS}
    rows = compare_with_paper(t_final=t_final, runs=runs)
    files: list[str] = []
    if out is not None:
        with write_results(out, kind="compare", force=force, report=False) as tmp:
            files = write_overlays(tmp, runs, formats)
    return Comparison(rows, files, out)
