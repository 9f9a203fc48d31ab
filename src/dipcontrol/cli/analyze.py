"""``dipcontrol analyze roa|robustness``: region of attraction and Monte Carlo robustness.

The analyses are :func:`dipcontrol.workflows.analysis.analyze` (an NMPC's region of attraction
by exact bisection, :func:`~dipcontrol.workflows.analysis.exact_roa`); this module parses,
calls and prints.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from dipcontrol.cli.common import (
    add_controller_arguments,
    add_limit_arguments,
    add_output_arguments,
    add_plant_arguments,
    add_rig_arguments,
    command_line,
    controller_from_args,
    dumps,
    effects_from_args,
    params_from_args,
)
from dipcontrol.workflows.analysis import ANALYSES, NMPC_TILT_TOL_DEG, analysis_controllers, analyze


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``analyze`` command and its flags to the subparsers ``sub`` of the ``dipcontrol`` parser."""
    p = sub.add_parser(
        "analyze",
        help="region of attraction or Monte Carlo robustness",
        description="roa: simulate a grid of initial tilts (theta1_0, theta2_0) and "
        "bisect the largest equal tilt; robustness: run the controller "
        "on N plants with parameter errors.",
    )
    p.add_argument("kind", choices=ANALYSES)
    add_plant_arguments(p)
    add_controller_arguments(p, default="report")
    p.add_argument("--compare", metavar="A,B,...", help="roa: rank several controller presets")
    add_limit_arguments(p)
    p.add_argument("--grid", type=int, default=101, help="roa: grid points per angle (>= 2)")
    p.add_argument(
        "--max-angle",
        type=float,
        default=30.0,
        metavar="DEG",
        help="roa: grid spans +-DEG in both angles (default 30)",
    )
    p.add_argument(
        "--t-final",
        type=float,
        default=None,
        metavar="S",
        help="horizon: roa default 10 s, robustness default 5 s",
    )
    p.add_argument("--samples", type=int, default=1000, help="robustness: number of plants")
    p.add_argument(
        "--spread",
        type=float,
        default=5.0,
        metavar="PCT",
        help="robustness: parameter errors uniform in +-PCT %% (default 5)",
    )
    p.add_argument("--seed", type=int, default=0, help="robustness: sampling seed")
    add_rig_arguments(
        p,
        ("noise_std", "delay", "sample_time"),
        "rig effects of robustness (off by default; the period 1 ms)",
        defaults={"delay": 0.0},
    )
    add_output_arguments(p, None, "print one JSON object (a list with --compare)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run ``dipcontrol analyze`` with the parsed arguments ``args``; return the exit code (0)."""
    params = params_from_args(args)
    compare = None if args.compare is None else [n.strip() for n in args.compare.split(",") if n.strip()]
    limits = (args.u_max, args.x_max)
    ctrls = analysis_controllers(args.kind, params, controller_from_args(args), compare, limits)
    done = analyze(
        args.kind,
        params,
        ctrls,
        args.out,
        force=args.force,
        command=command_line(args),
        grid=args.grid,
        max_angle=args.max_angle,
        t_final=args.t_final,
        u_max=args.u_max,
        x_max=args.x_max,
        samples=args.samples,
        spread=args.spread,
        seed=args.seed,
        effects=effects_from_args(args),
    )
    if args.json:
        print(dumps(done.results if args.compare else done.results[0]))
        return 0
    for r in done.results:
        print(_line(args.kind, r))
    if done.out_dir is not None:
        print(f"wrote images, JSON and report.html to {done.out_dir}", file=sys.stderr)
    return 0


def _fmt(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.2f}"


def _line(kind: str, r: dict[str, Any]) -> str:
    """One controller's result as the line ``analyze`` prints."""
    if "design" in r:  # the exact bisection of a controller the batch cannot run
        limit = "none" if r["u_max"] is None else f"{r['u_max']:g} N"
        track = "none" if r["x_max"] is None else f"{r['x_max']:g} m"
        d = r["design"]
        design = (
            f"; horizon {d['horizon']} x {d['sample_time'] * 1e3:g} ms, solver {d['solver']}"
            if d["type"] == "nmpc"
            else ""
        )
        return (
            f"{r['controller']:<12} force limit {limit:<8} track {track:<7} largest equal tilt "
            f"{r['max_equal_tilt_deg']:6.2f} deg (exact bisection to {NMPC_TILT_TOL_DEG:g} deg: "
            f"{r['runs']} closed loops of {r['t_final']:g} s, {r['seconds']:.1f} s{design})"
        )
    if kind == "roa":
        limit = "none" if r["u_max"] is None else f"{r['u_max']:g} N"
        return (
            f"{r['controller']:<12} force limit {limit:<8} largest equal tilt "
            f"{r['max_equal_tilt_deg']:6.2f} deg, recovered {r['success_fraction']:6.1%} of "
            f"the +-{r['theta_max_deg']:g} deg grid ({r['grid']}x{r['grid']}, "
            f"{r['seconds']:.1f} s)"
        )
    st, pf = r["settling_time"], r["peak_force"]
    return (
        f"{r['controller']}: {r['success_rate']:.1%} of {r['samples']} plants recovered "
        f"(+-{100 * r['spread']:g} %); settling median {_fmt(st['median'])} s, "
        f"p95 {_fmt(st['p95'])} s;"
        f" peak force median {pf['median']:.1f} N, p95 {pf['p95']:.1f} N "
        f"({r['seconds']:.1f} s)"
    )
