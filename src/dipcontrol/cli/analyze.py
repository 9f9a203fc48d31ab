"""``dipcontrol analyze roa|robustness``: region of attraction and Monte Carlo robustness.

``analyze roa --controller nmpc`` cannot use the batch grid (the compiled kernel runs linear
feedback laws, not a controller that solves an optimisation each sample): it bisects the largest
recovered equal tilt with the exact simulator, one NMPC closed loop per tested tilt, and says
how many runs and seconds that took.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from dipcontrol.cli.common import (
    add_controller_arguments,
    add_plant_arguments,
    controller_from_args,
    dumps,
    params_from_args,
)
from dipcontrol.control.nmpc import NMPC
from dipcontrol.control.presets import CONTROLLER_PRESETS, PAPER_SETPOINT
from dipcontrol.errors import ConfigError
from dipcontrol.io.controller_spec import build_controller
from dipcontrol.io.results import check_out_dir, staged_folder
from dipcontrol.model.params import Params
from dipcontrol.model.plant import DoublePendulumCart


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "analyze",
        help="region of attraction or Monte Carlo robustness",
        description="roa: simulate a grid of initial tilts (theta1_0, theta2_0) and "
        "bisect the largest equal tilt; robustness: run the controller "
        "on N plants with parameter errors.",
    )
    p.add_argument("kind", choices=("roa", "robustness"))
    add_plant_arguments(p)
    add_controller_arguments(p, default="report")
    p.add_argument("--compare", metavar="A,B,...", help="roa: rank several controller presets")
    p.add_argument("--u-max", type=float, metavar="N", help="force limit |u| <= N")
    p.add_argument("--x-max", type=float, metavar="M", help="track half-length |x| <= M")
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
    p.add_argument(
        "--noise-std",
        type=float,
        nargs=3,
        metavar=("X", "T1", "T2"),
        help="robustness: sensor noise std on x (m), theta1, theta2 (rad)",
    )
    p.add_argument("--delay", type=float, default=0.0, metavar="S", help="robustness: computation delay, s")
    p.add_argument(
        "--sample-time", type=float, metavar="S", help="robustness: controller period, s (default 1 ms)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object (a list with --compare)")
    p.add_argument("--out", metavar="DIR", help="also write the image and JSON into DIR")
    p.add_argument("--force", action="store_true", help="write into a non-empty --out")
    p.set_defaults(handler=run)


def _controllers(args: argparse.Namespace, lin, x_ref):
    if args.compare:
        names = [n.strip() for n in args.compare.split(",") if n.strip()]
        unknown = [n for n in names if n not in CONTROLLER_PRESETS]
        if unknown or not names:
            raise ConfigError(
                f"unknown controller(s) {', '.join(unknown) or '(none)'} in --compare; "
                f"known: {', '.join(CONTROLLER_PRESETS)}"
            )
        return [build_controller({"preset": n}, lin, x_ref=x_ref) for n in names]
    ctrl = build_controller(controller_from_args(args), lin, x_ref=x_ref, limits=(args.u_max, args.x_max))
    if ctrl.estimator is not None:
        raise ConfigError("analyze needs a state-feedback controller (not an LQG)")
    return [ctrl]


def run(args: argparse.Namespace) -> int:
    from dipcontrol.analysis import robustness
    from dipcontrol.viz import plots as viz

    params = params_from_args(args)
    lin = DoublePendulumCart(params).linearize()
    if args.kind == "robustness" and args.compare:
        raise ConfigError("--compare goes with analyze roa")
    x_ref = [0.0] * 6 if args.kind == "roa" else [PAPER_SETPOINT, 0, 0, 0, 0, 0]
    ctrls = _controllers(args, lin, x_ref)
    out = check_out_dir(args.out, args.force) if args.out else None
    if isinstance(ctrls[0], NMPC):
        return _nmpc_roa(args, params, ctrls[0], out)
    results, figures = [], []
    for ctrl in ctrls:
        if args.kind == "roa":
            res = robustness.region_of_attraction(
                params,
                ctrl,
                grid=args.grid,
                max_angle_deg=args.max_angle,
                t_final=args.t_final or 10.0,
                u_max=args.u_max,
                x_max=args.x_max,
            )
            fig = viz.plot_roa(res)
        else:
            if not 0 <= args.spread < 100:
                raise ConfigError(f"--spread is a percentage in [0, 100), got {args.spread}")
            res = robustness.monte_carlo(
                params,
                ctrl,
                samples=args.samples,
                spread=args.spread / 100,
                seed=args.seed,
                t_final=args.t_final or 5.0,
                u_max=args.u_max,
                x_max=args.x_max,
                sample_time=args.sample_time,
                noise_std=args.noise_std,
                delay=args.delay,
            )
            fig = viz.plot_monte_carlo(res)
        results.append(res.to_dict())
        figures.append((f"{args.kind}-{ctrl.name}", fig))
    if out is not None:
        with staged_folder(out) as tmp:
            for (stem, fig), result in zip(figures, results, strict=True):
                viz.save_figure(fig, tmp / stem)
                (tmp / f"{stem}.json").write_text(dumps(result), encoding="utf-8")
    if args.kind == "roa":
        results.sort(key=lambda r: -r["max_equal_tilt_deg"])
    if args.json:
        print(dumps(results if args.compare else results[0]))
        return 0
    for r in results:
        if args.kind == "roa":
            limit = "none" if r["u_max"] is None else f"{r['u_max']:g} N"
            print(
                f"{r['controller']:<12} force limit {limit:<8} largest equal tilt "
                f"{r['max_equal_tilt_deg']:6.2f} deg, recovered {r['success_fraction']:6.1%} of "
                f"the +-{r['theta_max_deg']:g} deg grid ({r['grid']}x{r['grid']}, "
                f"{r['seconds']:.1f} s)"
            )
        else:
            st, pf = r["settling_time"], r["peak_force"]

            def fmt(v: float | None) -> str:
                return "n/a" if v is None else f"{v:.2f}"

            print(
                f"{r['controller']}: {r['success_rate']:.1%} of {r['samples']} plants recovered "
                f"(+-{100 * r['spread']:g} %); settling median {fmt(st['median'])} s, "
                f"p95 {fmt(st['p95'])} s;"
                f" peak force median {pf['median']:.1f} N, p95 {pf['p95']:.1f} N "
                f"({r['seconds']:.1f} s)"
            )
    if out is not None:
        print(f"wrote images and JSON to {out}", file=sys.stderr)
    return 0


#: Tolerance (deg) of the NMPC's equal-tilt bisection (each step is one closed loop).
NMPC_TILT_TOL_DEG = 0.05


def _nmpc_roa(args: argparse.Namespace, params: Params, ctrl: NMPC, out: Path | None) -> int:
    """``analyze roa`` of an NMPC: exact bisection of the largest equal tilt (module docstring)."""
    from dipcontrol.analysis.equal_tilt import equal_tilt_by_bisection

    if args.kind != "roa":
        raise ConfigError(
            "analyze robustness runs the batch kernel, which cannot run an NMPC; "
            "use analyze roa --controller nmpc, or dipcontrol run with [rig] effects"
        )
    t_final = args.t_final or 10.0
    clock = time.perf_counter()
    tilt, runs = equal_tilt_by_bisection(
        params, ctrl, t_final, args.u_max, args.x_max, tol_deg=NMPC_TILT_TOL_DEG
    )
    seconds = time.perf_counter() - clock
    result = {
        "controller": ctrl.name,
        "u_max": args.u_max,
        "x_max": args.x_max,
        "max_equal_tilt_deg": tilt,
        "method": "exact bisection (DOP853, one NMPC closed loop per tilt; the batch grid does not apply)",
        "tol_deg": NMPC_TILT_TOL_DEG,
        "runs": runs,
        "t_final": t_final,
        "seconds": seconds,
        "nmpc": ctrl.describe(),
    }
    result["nmpc"].pop("solve_times", None)
    if out is not None:
        with staged_folder(out) as tmp:
            (tmp / f"roa-{ctrl.name}.json").write_text(dumps(result), encoding="utf-8")
    if args.json:
        print(dumps(result))
        return 0
    limit = "none" if args.u_max is None else f"{args.u_max:g} N"
    track = "none" if args.x_max is None else f"{args.x_max:g} m"
    print(
        f"{ctrl.name:<12} force limit {limit:<8} track {track:<7} largest equal tilt {tilt:6.2f} deg "
        f"(exact bisection to {NMPC_TILT_TOL_DEG:g} deg: {runs} closed loops of {t_final:g} s, "
        f"{seconds:.1f} s; horizon {ctrl.horizon} x {ctrl.sample_time * 1e3:g} ms, solver {ctrl.solver})"
    )
    if out is not None:
        print(f"wrote JSON to {out}", file=sys.stderr)
    return 0
