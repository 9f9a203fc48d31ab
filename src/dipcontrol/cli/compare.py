"""``dipcontrol compare``: the paper's Tables III-V next to our numbers (linear and nonlinear)."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from dipcontrol.analysis.paper import METRICS
from dipcontrol.cli.common import add_format_argument, add_output_arguments, dumps
from dipcontrol.io.results import default_out_dir
from dipcontrol.sim.outcome import SETTLING_DEFINITIONS
from dipcontrol.workflows.compare import compare_paper


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``compare`` command and its flags to the subparsers ``sub`` of the ``dipcontrol`` parser."""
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
    p.add_argument(
        "--plot",
        action="store_true",
        help="also write one overlay figure per signal (cart, theta1, theta2, u) into --out",
    )
    add_output_arguments(p, "compare", "print a JSON list of rows")
    add_format_argument(p)
    p.set_defaults(handler=run)


def _cell(ours: float | None, paper: float) -> str:
    if ours is None or not np.isfinite(ours):
        return f"{'n/a':>8} {paper:>7.4f}       "
    rel = f"{100 * (ours - paper) / abs(paper):+6.1f}%" if paper else "       "
    return f"{ours:>8.4f} {paper:>7.4f} {rel}"


def run(args: argparse.Namespace) -> int:
    """Run ``dipcontrol compare`` with the parsed arguments ``args``; return the exit code (0)."""
    out = (args.out or default_out_dir("compare")) if args.plot else None
    done = compare_paper(args.t_final, out, force=args.force, formats=args.format)
    rows = done.rows
    if done.out_dir is not None:
        print(f"wrote {len(done.files)} figures to {done.out_dir}", file=sys.stderr)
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
