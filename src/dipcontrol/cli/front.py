"""``dipcontrol tune --method nsga2``: the Pareto front of LQR weights on the nonlinear plant.

Checks the flags that do not go with nsga2, calls :func:`dipcontrol.workflows.front.run_front`
(which writes the folder) and prints the front's ends, the picked point and where the paper's
designs stand.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from dipcontrol.cli.common import dumps, plant_flags
from dipcontrol.errors import ConfigError
from dipcontrol.io.results import default_out_dir
from dipcontrol.tuning.pareto import FRONT_OBJECTIVES, FrontProgress, ParetoResult
from dipcontrol.workflows.front import DEFAULT_OBJECTIVES, run_front


def run(args: argparse.Namespace, progress: Any, search: dict[str, Any]) -> int:
    """The handler of ``tune --method nsga2``; ``progress`` is called with FrontProgress and
    ``search`` holds the options it shares with GA/PSO (the plant, the output, the search box)."""
    if args.objective is not None:
        raise ConfigError("--objective goes with --method pso|ga; nsga2 takes --objectives A,B")
    if args.requirements or args.tol is not None:
        raise ConfigError("--requirements and --tol go with --method pso|ga, not nsga2")
    if args.plant not in (None, "nonlinear"):
        raise ConfigError("nsga2 scores on the nonlinear plant; drop --plant or give nonlinear")
    try:
        front = run_front(
            args.out or default_out_dir("tune-nsga2"),
            objectives=args.objectives or DEFAULT_OBJECTIVES,
            pick=args.pick,
            plant_flags=plant_flags(args),
            progress=progress,
            max_points=args.max_points,
            **search,
        )
    finally:
        progress.close()
    if args.json:
        print(dumps({**front.document, "out_dir": str(front.out_dir)}))
    else:
        print(summary(front.result, front.row, front.pick, front.out_dir, front.reproduce))
    return 0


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
            f"wrote pareto.csv, pareto.png, result.json, history.csv, tuned.toml, report.html to {out}",
            f"run the picked point: {reproduce}",
        ]
    return "\n".join(lines)


__all__ = ["DEFAULT_OBJECTIVES", "FrontProgress", "run", "summary"]
