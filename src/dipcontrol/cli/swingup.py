"""``dipcontrol swingup``: plan a swing-up, track it with TVLQR, catch it, write the results folder."""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from dipcontrol.cli.common import add_plant_arguments, command_line, dumps, params_from_args
from dipcontrol.errors import ConfigError
from dipcontrol.formats import read_toml
from dipcontrol.io.results import check_out_dir, default_out_dir, staged_folder
from dipcontrol.model.params import Params
from dipcontrol.model.plant import EQUILIBRIA

#: Options of a swing-up scenario (scenario.toml's [swingup] table) and their defaults.
DEFAULTS: dict[str, Any] = {
    "from": "down-down",
    "u_max": 20.0,
    "x_max": 0.5,
    "T": None,
    "starts": 3,
    "seed": 0,
    "N": 50,
    "t_final": None,
    "sample_time": None,
    "delay": 0.0,
    "noise_std": None,
    "tracker": "tvlqr",
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "swingup",
        help="swing the pendulum up from a start state and catch it",
        description="Plan the shortest (or a given-T) swing-up by direct collocation "
        "under the force and track limits, track it with TVLQR, hand off "
        "to the balancing LQR, simulate the closed loop on the nonlinear "
        "plant and write plan.csv, trajectory.csv, metrics.json, "
        "scenario.toml, plots, animation.gif and report.html into --out.",
    )
    p.add_argument("--config", metavar="FILE", help="swing-up scenario.toml (flags override it)")
    add_plant_arguments(p)
    p.add_argument(
        "--from",
        dest="start",
        metavar="STATE",
        nargs="+",
        help=f"start: {', '.join(EQUILIBRIA)} or 6 numbers (default down-down)",
    )
    p.add_argument("--u-max", type=float, metavar="N", help="force limit |u| <= N (default 20)")
    p.add_argument("--x-max", type=float, metavar="M", help="track half-length |x| <= M (default 0.5)")
    p.add_argument("--T", type=float, metavar="S", help="swing-up time (default: the shortest feasible)")
    p.add_argument("--starts", type=int, metavar="N", help="initial guesses per winding (default 3)")
    p.add_argument("--seed", type=int, help="seed of the initial guesses and the noise (default 0)")
    p.add_argument("--N", type=int, metavar="N", help="collocation intervals (default 50)")
    p.add_argument("--t-final", type=float, metavar="S", help="simulated time (default T + 3 s)")
    p.add_argument(
        "--tracker",
        choices=("tvlqr", "nmpc"),
        help="tracking controller: TVLQR (default) or the nonlinear MPC (50 Hz, 0.5 s "
        "horizon, the limits as hard constraints)",
    )
    r = p.add_argument_group("rig effects (off by default)")
    r.add_argument("--sample-time", type=float, metavar="S", help="controller period (ZOH), s")
    r.add_argument("--delay", type=float, metavar="S", help="computation delay, s")
    r.add_argument(
        "--noise-std",
        type=float,
        nargs=3,
        metavar=("X", "T1", "T2"),
        help="sensor noise std on x (m), theta1, theta2 (rad)",
    )
    m = p.add_argument_group("robustness (off by default)")
    m.add_argument(
        "--monte-carlo",
        type=int,
        metavar="N",
        help="also run the ten robustness cases "
        "and N plants with parameter errors (batch kernel); writes robustness.json/.png",
    )
    m.add_argument(
        "--spread",
        type=float,
        default=5.0,
        metavar="PCT",
        help="Monte Carlo parameter errors uniform in +-PCT %% (default 5)",
    )
    p.add_argument("--out", metavar="DIR", help="results folder (default runs/<time>-swingup)")
    p.add_argument("--force", action="store_true", help="write into a non-empty --out")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument("--no-animation", action="store_true", help="skip animation.gif")
    p.set_defaults(handler=run)


def options_from_args(args: argparse.Namespace) -> tuple[Params, dict[str, Any]]:
    """The plant and the resolved options: scenario file (if any), then the flags."""
    opts = dict(DEFAULTS)
    params = Params()
    if args.config:
        data = read_toml(args.config, "swing-up scenario", error=ConfigError)
        table = data.get("swingup", {})
        unknown = sorted(set(table) - set(DEFAULTS))
        if unknown:
            raise ConfigError(
                f"unknown key(s) {', '.join(unknown)} in [swingup] of {args.config}; "
                f"known: {', '.join(DEFAULTS)}"
            )
        opts.update(table)
        if "params" in data:
            params = Params.from_dict(data["params"])
    if args.preset or args.params or args.mjcf:
        params = params_from_args(args)
    if args.start is not None:
        if len(args.start) == 1:
            opts["from"] = args.start[0]
        elif len(args.start) == 6:
            try:
                opts["from"] = [float(v) for v in args.start]
            except ValueError:
                raise ConfigError("--from takes a state name or 6 numbers") from None
        else:
            raise ConfigError(f"--from takes a state name or 6 numbers, got {len(args.start)} values")
    for key in ("u_max", "x_max", "T", "starts", "seed", "N", "t_final", "sample_time", "delay", "tracker"):
        value = getattr(args, key)
        if value is not None:
            opts[key] = value
    if args.noise_std is not None:
        opts["noise_std"] = list(args.noise_std)
    return params, opts


def _effects(opts: dict[str, Any]) -> Any:
    from dipcontrol.sim import RigEffects

    if opts["sample_time"] is None and not opts["delay"] and opts["noise_std"] is None:
        return None
    default_period = 0.02 if opts["tracker"] == "nmpc" else 0.005  # the NMPC's own period
    return RigEffects(
        sample_time=default_period if opts["sample_time"] is None else opts["sample_time"],
        delay=float(opts["delay"]),
        noise_std=None if opts["noise_std"] is None else tuple(opts["noise_std"]),
        seed=int(opts["seed"]),
    )


def _scenario_toml(params: Params, opts: dict[str, Any], T: float) -> str:
    import tomli_w

    table = {k: v for k, v in opts.items() if v is not None}
    table["T"] = T  # resolved: rerunning plans the same T
    return (
        "# dipcontrol swingup scenario (resolved); rerun: dipcontrol swingup --config THIS_FILE\n"
        + tomli_w.dumps({"swingup": table, "params": params.to_dict()})
    )


def run(args: argparse.Namespace) -> int:
    from dipcontrol.analysis.evaluation import evaluate
    from dipcontrol.planning.plan import PlanningError
    from dipcontrol.workflows.swingup import swing_up

    clock = time.perf_counter()
    params, opts = options_from_args(args)
    out = Path(args.out) if args.out else default_out_dir("swingup")
    check_out_dir(out, args.force)
    if args.monte_carlo is not None and (args.monte_carlo < 1 or not 0 <= args.spread < 100):
        raise ConfigError(
            f"--monte-carlo takes a number of plants >= 1 and --spread a percentage in "
            f"[0, 100), got {args.monte_carlo} and {args.spread}"
        )
    try:
        result = swing_up(
            params,
            x0=opts["from"],
            u_max=opts["u_max"],
            x_max=opts["x_max"],
            T=opts["T"],
            t_final=opts["t_final"],
            effects=_effects(opts),
            N=opts["N"],
            starts=opts["starts"],
            seed=opts["seed"],
            tracker=opts["tracker"],
        )
    except PlanningError as exc:
        raise ConfigError(str(exc)) from None
    plan, traj = result.plan, result.trajectory
    summary = {**result.to_dict(), "seconds": time.perf_counter() - clock, "out_dir": str(out)}
    robust = None
    if args.monte_carlo is not None:
        from dipcontrol.analysis.swingup_robustness import swingup_robustness

        robust = swingup_robustness(
            plan,
            result.controller,
            samples=args.monte_carlo,
            spread=args.spread / 100,
            seed=opts["seed"],
            t_final=opts["t_final"],
        )
        summary["robustness"] = robust[0]
    metrics = {
        **summary,
        "closed_loop": evaluate(traj),
        "command": command_line(args),
        "params": params.to_dict(),
    }
    solve = traj.inputs["controller"].get("solve_stats")
    if solve is not None:  # the NMPC tracker's per-step solve times
        metrics["solve_time"] = solve
    with staged_folder(out) as tmp:
        table = np.column_stack([plan.t, plan.x, plan.u])
        np.savetxt(
            tmp / "plan.csv",
            table,
            delimiter=",",
            comments="",
            header="t,x,xdot,theta1,theta1dot,theta2,theta2dot,u",
        )
        traj.to_csv(str(tmp / "trajectory.csv"))
        (tmp / "metrics.json").write_text(dumps(metrics), encoding="utf-8")
        (tmp / "scenario.toml").write_text(_scenario_toml(params, opts, plan.T), encoding="utf-8")
        from dipcontrol.viz.plots import plot_plan_tracking, save_figure

        dense = np.linspace(0.0, plan.T, 4 * plan.N + 1)
        save_figure(
            plot_plan_tracking(
                dense, plan.state_at(dense), plan.force_at(dense), traj, plan.u_max, plan.x_max
            ),
            tmp / "swingup",
        )
        if robust is not None:
            from dipcontrol.viz.plots import plot_swingup_robustness

            (tmp / "robustness.json").write_text(dumps(robust[0]), encoding="utf-8")
            save_figure(
                plot_swingup_robustness(robust[0], robust[1].peak_force, robust[1].success),
                tmp / "robustness",
            )
        if solve is not None:
            from dipcontrol.viz.plots import plot_solve_times

            times = traj.inputs["controller"]["solve_times"]
            save_figure(
                plot_solve_times(times["t"], times["seconds"], solve["sample_time_ms"] / 1e3),
                tmp / "solve_time",
            )
        if not args.no_animation:
            from dipcontrol.model.plant import DoublePendulumCart
            from dipcontrol.viz.animation import Animator

            Animator(traj, DoublePendulumCart(params)).save_gif(tmp / "animation.gif")
        from dipcontrol.viz.report import build_report

        build_report(tmp)
    if args.json:
        print(dumps(summary))
    else:
        p = summary["plan"]
        caught = summary["t_caught"]
        print(
            f"plan: T = {p['T']:.3f} s, windings {tuple(p['windings'])}, max |u| = {p['max_abs_u']:.2f} N, "
            f"max |x| = {p['max_abs_x']:.3f} m; {p['starts']['converged']} of {p['starts']['tried']} "
            f"starts converged in {p['solve_seconds']:.2f} s"
        )
        when = "never" if math.isnan(caught) else f"{caught:.2f} s"
        print(
            f"status: {summary['status']} ({traj.message}); caught at {when}; "
            f"max |u| = {summary['max_abs_u']:.2f} N, max |x| = {summary['max_abs_x']:.3f} m"
        )
        if robust is not None:
            print(_robustness_table(robust[0]))
        if solve is not None:
            print(
                f"tracker nmpc: solve time median {solve['median_ms']:.2f} ms, "
                f"p95 {solve['p95_ms']:.2f} ms, max {solve['max_ms']:.2f} ms "
                f"per {solve['sample_time_ms']:g} ms step, "
                f"{solve['fallbacks']} fallbacks"
            )
        print(
            f"wrote plan.csv, trajectory.csv, metrics.json, scenario.toml, plots"
            f"{'' if args.no_animation else ', animation.gif'} and report.html to {out}"
        )
    return 0


def _robustness_table(r: dict[str, Any]) -> str:
    """The ten cases and the Monte Carlo as a plain-text table."""
    lines = [f"{'case':30s} {'status':12s} {'max|u| N':>9} {'max|x| m':>9}  velocities from"]
    for c in r["cases"]:
        lines.append(
            f"{c['case']:30s} {c['status']:12s} {c['max_abs_u']:9.2f} {c['max_abs_x']:9.3f}  {c['estimator']}"
        )
    mc = r["monte_carlo"]
    lines.append(
        f"{r['cases_passed']} of {len(r['cases'])} cases swing up and stay on the rail; "
        f"Monte Carlo: {mc['successes']} of {mc['samples']} plants "
        f"(+-{100 * mc['spread']:g} %) recovered, "
        f"worst |x| {mc['worst_abs_x']:.3f} m, worst |u| {mc['worst_abs_u']:.2f} N"
    )
    return "\n".join(lines)
