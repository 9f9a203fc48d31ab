"""``dipcontrol benchmark``: score a controller on the robustness suite; ``leaderboard``: rank them."""

from __future__ import annotations

import argparse

from dipcontrol.analysis.benchmark import TASKS, reduced_cases
from dipcontrol.cli.common import (
    add_controller_arguments,
    add_output_arguments,
    add_plant_arguments,
    command_line,
    controller_from_args,
    dumps,
    params_from_args,
)
from dipcontrol.errors import ConfigError
from dipcontrol.io.results import default_out_dir, inputs_toml
from dipcontrol.workflows.benchmark import (
    benchmark_controller,
    benchmark_summary,
    leaderboard_markdown,
    run_benchmark,
    write_leaderboard,
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``benchmark`` and ``leaderboard`` commands to the subparsers ``sub``."""
    p = sub.add_parser(
        "benchmark",
        help="score a controller on the robustness suite (RealAIGym's six criteria)",
        description="Run the suite of docs/benchmark.md (model parameters, sensor noise, force "
        "noise, actuator response, delay, pushes; 743 cases of 10 s, |u| <= 20 N, |x| <= 0.5 m) "
        "for a balancing controller (--controller / --controller-file) or a swing-up (plan and "
        "tracker flags), score it, and write benchmark.json, cases.csv, scores.png and "
        "report.html into --out.",
    )
    p.add_argument(
        "--task", choices=TASKS, required=True, help="swingup (from hanging) or balance (3 deg tilt)"
    )
    add_plant_arguments(p)
    add_controller_arguments(p, None)
    s = p.add_argument_group("swing-up controller (--task swingup)")
    s.add_argument("--tracker", choices=("tvlqr", "nmpc"), help="tracking controller (default tvlqr)")
    s.add_argument("--T", type=float, metavar="S", help="plan duration (default: the shortest feasible)")
    s.add_argument("--N", type=int, metavar="N", help="collocation intervals (default 50)")
    s.add_argument("--starts", type=int, metavar="N", help="initial guesses per winding (default 3)")
    s.add_argument("--seed", type=int, help="seed of the plan's initial guesses (default 0)")
    s.add_argument("--u-margin", type=float, metavar="N", help="plan |u| <= 20 - N (default 0)")
    s.add_argument("--x-margin", type=float, metavar="M", help="plan |x| <= 0.5 - M (default 0)")
    s.add_argument("--Q", type=float, nargs=6, metavar="Q", help="the tracker's diagonal state weight")
    s.add_argument("--R", type=float, metavar="R", help="the tracker's force weight")
    s.add_argument("--sample-time", type=float, metavar="S", help="the tracker's period, s")
    s.add_argument("--estimator", choices=("ekf",), help="track on an extended Kalman filter's estimate")
    s.add_argument(
        "--process-noise", type=float, metavar="X", help="the filter's default process noise times X"
    )
    s.add_argument(
        "--estimator-delay",
        type=float,
        metavar="S",
        help="a delay-aware filter (whole samples) and the tracker at t + S (a predictor)",
    )
    s.add_argument(
        "--ensemble",
        type=float,
        metavar="W",
        help="plan one force for the nominal plant, J x 2, l x 1.1, l x 0.9 and b2 = 0.05, "
        "the end spread weighted W",
    )
    r = p.add_argument_group("suite (default: the full suite)")
    r.add_argument(
        "--reduced",
        type=int,
        nargs=3,
        metavar=("LEVELS", "REPS", "PUSHES"),
        help="a smaller suite with the full suite's seeds: LEVELS per sweep, REPS per noise level, "
        "PUSHES profiles",
    )
    r.add_argument("--scheduler", metavar="ADDRESS", help="run the cases on a Dask distributed scheduler")
    add_output_arguments(p, "benchmark", "print benchmark.json's scores as one JSON object")
    p.set_defaults(handler=run)

    q = sub.add_parser(
        "leaderboard",
        help="rank benchmark folders per task",
        description="Read the benchmark folders DIR... and write leaderboard.md, leaderboard.csv and "
        "leaderboard.json (ranked per task by robustness, then performance score) into --out.",
    )
    q.add_argument("folders", nargs="+", metavar="DIR", help="benchmark folders (one per controller)")
    add_output_arguments(q, "leaderboard", "print the ranked rows as JSON")
    q.set_defaults(handler=run_leaderboard)


def run(args: argparse.Namespace) -> int:
    """Run ``dipcontrol benchmark``; return the exit code (0)."""
    params = params_from_args(args)
    keys = (
        "tracker",
        "T",
        "N",
        "starts",
        "seed",
        "u_margin",
        "x_margin",
        "Q",
        "R",
        "sample_time",
        "estimator",
        "process_noise",
        "estimator_delay",
        "ensemble",
    )
    swingup = {k: getattr(args, k) for k in keys}
    given = {k: v for k, v in swingup.items() if v is not None}
    table = controller_from_args(args)
    if args.task == "swingup" and table is not None:
        raise ConfigError("--task swingup takes the swing-up flags (--tracker, --T, ...), not --controller")
    if args.task == "balance" and given:
        raise ConfigError(
            f"--task balance takes --controller or --controller-file, not --{next(iter(given))}"
        )
    controller = benchmark_controller(args.task, params, table, given)
    cases = None if args.reduced is None else reduced_cases(*args.reduced, n_links=params.n_links)
    options = {"task": args.task, "controller": table or {}, "swingup": given, "reduced": args.reduced or []}
    result = run_benchmark(
        args.task,
        params,
        controller,
        args.out or default_out_dir("benchmark"),
        cases=cases,
        scheduler=args.scheduler,
        force=args.force,
        command=command_line(args),
        inputs=inputs_toml("benchmark", options, params),
    )
    doc = result.document
    if args.json:
        keys = (
            "task",
            "controller",
            "engine",
            "robustness_score",
            "criterion_scores",
            "performance",
            "seconds",
        )
        print(dumps({k: doc[k] for k in keys}))
    else:
        print(benchmark_summary(doc))
    return 0


def run_leaderboard(args: argparse.Namespace) -> int:
    """Run ``dipcontrol leaderboard``; return the exit code (0)."""
    rows = write_leaderboard(
        args.folders, args.out or default_out_dir("leaderboard"), force=args.force, command=command_line(args)
    )
    print(dumps(rows) if args.json else leaderboard_markdown(rows), end="" if not args.json else "\n")
    return 0
