"""``dipcontrol tune --method nsga2``: the Pareto front of LQR weights on the nonlinear plant.

Runs :func:`dipcontrol.tuning.pareto.pareto_front`, prints the front's ends, the picked point
and where the paper's designs stand, and writes into ``--out`` (all or nothing, through
:func:`dipcontrol.io.results.staged_folder`): ``pareto.csv`` (one row per front point),
``pareto.png`` (pairwise scatter with the paper's designs), ``result.json``, ``history.csv``
and ``tuned.toml`` (the ``--pick`` point as a ``[controller]`` table whose name says which
point of which front it is, for ``dipcontrol run --controller-file``).
"""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from dipcontrol.cli.common import command_line, dumps, params_from_args
from dipcontrol.errors import ConfigError
from dipcontrol.io.results import check_out_dir, default_out_dir, staged_folder
from dipcontrol.tuning.pareto import (
    FRONT_OBJECTIVES,
    FrontProgress,
    ParetoResult,
    check_pick,
    pareto_front,
    parse_objectives,
)

DEFAULT_OBJECTIVES = "settling,peak_force"


def run_front(args: argparse.Namespace, progress: Any, tilts: np.ndarray | None) -> int:
    """The handler of ``tune --method nsga2``; ``progress`` is called with FrontProgress."""
    if args.objective is not None:
        raise ConfigError("--objective goes with --method pso|ga; nsga2 takes --objectives A,B")
    if args.requirements or args.tol is not None:
        raise ConfigError("--requirements and --tol go with --method pso|ga, not nsga2")
    if args.plant not in (None, "nonlinear"):
        raise ConfigError("nsga2 scores on the nonlinear plant; drop --plant or give nonlinear")
    objectives = parse_objectives(args.objectives or DEFAULT_OBJECTIVES)
    pick = check_pick(args.pick, objectives)
    out = check_out_dir(args.out or default_out_dir("tune-nsga2"), args.force)
    params = params_from_args(args)
    try:
        result = pareto_front(
            objectives,
            args.population,
            args.generations,
            args.seed,
            args.space,
            args.scaling,
            lower=args.lb,
            upper=args.ub,
            u_max=args.u_max,
            params=params,
            t_final=args.t_final,
            tilts=tilts,
            max_points=args.max_points,
            time_limit=args.time_limit,
            progress=progress,
        )
    finally:
        progress.close()
    row = result.pick(pick)
    spec = result.controller_spec(row, pick)
    reproduce = _reproduce(args, out / "tuned.toml", result.u_max, result.t_final)
    command = command_line(args)
    document = {
        **result.to_dict(),
        "pick": {
            "spec": pick,
            "point": row + 1,
            "controller": spec,
            "values": result.point(row),
            "reproduce": reproduce,
        },
        "command": command,
    }
    from dipcontrol.viz.plots import plot_pareto, save_figure

    labels = [FRONT_OBJECTIVES[n].label for n in objectives]
    designs = {
        name: [d["values"].get(FRONT_OBJECTIVES[n].column, np.nan) for n in objectives]
        for name, d in result.designs.items()
    }
    fig = plot_pareto(
        result.values,
        labels,
        designs,
        picked=row,
        title=f"NSGA-II front ({result.space} space"
        + (f", |u| <= {result.u_max:g} N)" if result.u_max else ")"),
    )
    header = "".join(
        f"# {line}\n"
        for line in (
            command or "dipcontrol tune --method nsga2",
            f"{spec['name']}: "
            + ", ".join(f"{c} = {document['pick']['values'][c]:.6g}" for c in result.columns),
            f"reproduce: {reproduce}",
        )
    )
    with staged_folder(out) as tmp:
        (tmp / "tuned.toml").write_text(header + tomli_w.dumps({"controller": spec}), encoding="utf-8")
        (tmp / "pareto.csv").write_text(result.csv_text(), encoding="utf-8")
        (tmp / "result.json").write_text(dumps(document), encoding="utf-8")
        (tmp / "history.csv").write_text(
            "generation,evaluations,front_size\n"
            + "".join(f"{int(g)},{int(e)},{int(m)}\n" for g, e, m in result.history),
            encoding="utf-8",
        )
        save_figure(fig, tmp / "pareto")
    if args.json:
        print(dumps({**document, "out_dir": str(out)}))
    else:
        print(summary(result, row, pick, out, reproduce))
    return 0


def _reproduce(args: argparse.Namespace, tuned: Path, u_max: float | None, t_final: float) -> str:
    """The ``dipcontrol run`` command that runs the picked point on the front's scenario."""
    words = ["dipcontrol", "run", "--controller-file", str(tuned)]
    if args.preset:
        words += ["--preset", args.preset]
    if args.params:
        words += ["--params", args.params]
    if args.mjcf:
        words += ["--mjcf", args.mjcf]
    if u_max is not None:
        words += ["--u-max", f"{u_max:g}"]
    if t_final != 10.0:
        words += ["--t-final", f"{t_final:g}"]
    return shlex.join(words)


def _values(result: ParetoResult, values: dict[str, float] | list[float]) -> str:
    if isinstance(values, dict):
        values = [values.get(c, np.nan) for c in result.columns]
    return ", ".join(
        f"{n} {v:.4g} {FRONT_OBJECTIVES[n].unit}" for n, v in zip(result.objectives, values, strict=True)
    )


def summary(result: ParetoResult, row: int, pick: str, out: Path | None, reproduce: str) -> str:
    """The human-readable report ``dipcontrol tune --method nsga2`` prints."""
    r = result
    lines = [
        f"NSGA-II front of {', '.join(r.objectives)} on the nonlinear plant (batch RK4, 1 ms), "
        f"space {r.space} ({r.scaling} scaling), seed {r.seed}"
        + (f", |u| <= {r.u_max:g} N" if r.u_max else ""),
        f"stopped on {r.stop_reason} after {r.generations} generations, {r.evaluations} "
        f"evaluations, {r.seconds:.2f} s search + {r.check_seconds:.2f} s checks",
        f"front: {r.size} points"
        + (
            f" (roa re-measured on DOP853; {r.dropped} dropped as dominated then)"
            if r.roa_search is not None
            else ""
        ),
    ]
    for j, name in enumerate(r.objectives):
        best = int(np.argmin(r.values[:, j] * FRONT_OBJECTIVES[name].sense))
        lines.append(f"  best {name}: point {best + 1}: {_values(r, r.values[best])}")
    lines += [
        f"picked ({pick}): point {row + 1}: {_values(r, r.values[row])}",
        "  Q = diag(" + ", ".join(f"{q:.6g}" for q in r.Q[row]) + f"), R = {r.R[row]:.6g}",
        "",
        "paper's designs on the same definitions:",
    ]
    for name, d in r.designs.items():
        if not d["stabilises"]:
            where = f"{d['status']} from the paper's x0"
        elif d["on_front"]:
            where = "on the front"
        elif d["dominated_by"]:
            where = f"dominated by point {d['dominated_by'][0]}"
        else:
            where = "NOT dominated by the front"
        shown = "" if not d["stabilises"] else _values(r, d["values"]) + ": "
        lines.append(f"  {name:<12} {shown}{where}")
    if r.seeded:
        lines.append(f"(seeded into the first population: {', '.join(r.seeded)})")
    if out is not None:
        lines += [
            f"wrote pareto.csv, pareto.png, result.json, history.csv, tuned.toml to {out}",
            f"run the picked point: {reproduce}",
        ]
    return "\n".join(lines)


__all__ = ["DEFAULT_OBJECTIVES", "FrontProgress", "run_front", "summary"]
