"""``dipcontrol report RUN_DIR``: rebuild report.html from a results folder's files (no simulation)."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``report`` command and its flags to the subparsers ``sub`` of the ``dipcontrol`` parser."""
    p = sub.add_parser(
        "report",
        help="rebuild report.html of a results folder",
        description="Write RUN_DIR/report.html from the files of a results folder of any kind "
        "(run, swingup, tune, front, analysis: its metrics.json or result.json, the resolved "
        "inputs, trajectory.csv, plots, animation.gif) without simulating again.",
    )
    p.add_argument(
        "run_dir", metavar="RUN_DIR", help="a folder written by dipcontrol run, swingup, tune or analyze"
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run ``dipcontrol report`` with the parsed arguments ``args``; return the exit code (0)."""
    from dipcontrol.viz.report import build_report

    print(f"wrote {build_report(args.run_dir)}")
    return 0
