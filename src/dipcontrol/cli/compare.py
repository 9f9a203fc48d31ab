"""``dipcontrol compare``: the paper's Tables III-V next to our numbers (linear and nonlinear)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from dipcontrol.analysis.paper import METRICS, compare_with_paper, paper_trajectories
from dipcontrol.cli.common import add_format_argument, dumps
from dipcontrol.errors import ConfigError
from dipcontrol.io.results import check_out_dir, default_out_dir, staged_folder
from dipcontrol.sim.outcome import SETTLING_DEFINITIONS


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="the paper's Tables III-V side by side with ours",
        description="Simulate every controller of the paper (pole placement, "
        "Q1-Q4, GA, PSO) and compare with its printed tables.",
    )
    p.add_argument(
        "--t-final",
        type=float,
        default=10.0,
        metavar="S",
        help="simulated time in s (default 10); yfinal = y(t_final)",
    )
    p.add_argument("--json", action="store_true", help="print a JSON list of rows")
    p.add_argument(
        "--plot",
        action="store_true",
        help="also write one overlay figure per signal (cart, theta1, theta2, u)",
    )
    p.add_argument("--out", metavar="DIR", help="folder for --plot (default runs/<time>-compare)")
    add_format_argument(p)
    p.add_argument("--force", action="store_true", help="write into a non-empty --out")
    p.set_defaults(handler=run)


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


def _cell(ours: float | None, paper: float) -> str:
    if ours is None or not np.isfinite(ours):
        return f"{'n/a':>8} {paper:>7.4f}       "
    rel = f"{100 * (ours - paper) / abs(paper):+6.1f}%" if paper else "       "
    return f"{ours:>8.4f} {paper:>7.4f} {rel}"


def run(args: argparse.Namespace) -> int:
    if not args.t_final > 0:
        raise ConfigError(f"--t-final must be > 0, got {args.t_final}")
    out = check_out_dir(args.out or default_out_dir("compare"), args.force) if args.plot else None
    runs = {plant: paper_trajectories(args.t_final, plant) for plant in ("linear", "nonlinear")}
    rows = compare_with_paper(t_final=args.t_final, runs=runs)
    if out is not None:
        with staged_folder(out) as tmp:
            files = write_overlays(tmp, runs, args.format)
        print(f"wrote {len(files)} figures to {out}", file=sys.stderr)
    if args.json:
        print(dumps([{k: v for k, v in r.items() if k != "relative_difference"} for r in rows]))
        return 0
    head = "".join(f"{m.replace('_', ' '):^24}" for m in METRICS)
    for plant in ("linear", "nonlinear"):
        print(f"\n{plant} plant, {args.t_final:g} s (ours / paper / difference)")
        print(f"{'controller':<12}{'signal':<8}{'status':<12}{head}")
        for r in (r for r in rows if r["plant"] == plant):
            cells = "".join(_cell(r[m], r["paper"][m]) for m in METRICS)
            print(f"{r['controller']:<12}{r['signal']:<8}{r['status']:<12}{cells}")
    print(f"\nsettling time = {SETTLING_DEFINITIONS['stepinfo']}, as in the paper's tables")
    return 0
