"""The Pareto front of LQR weights and its results folder (``dipcontrol tune --method nsga2``)."""

from __future__ import annotations

import shlex
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from dipcontrol.io.results import check_out_dir, inputs_toml, write_results
from dipcontrol.model.params import Params
from dipcontrol.tuning.pareto import (
    FRONT_OBJECTIVES,
    ParetoResult,
    check_pick,
    pareto_front,
    parse_objectives,
)

__all__ = ["DEFAULT_OBJECTIVES", "FrontRun", "reproduce_command", "run_front"]

DEFAULT_OBJECTIVES = "settling,peak_force"
"""The objectives of ``dipcontrol tune --method nsga2`` unless given."""


def reproduce_command(tuned: Path, plant_flags: Sequence[str], u_max: float | None, t_final: float) -> str:
    """The ``dipcontrol run`` command that runs the picked point (``tuned``, its tuned.toml) on
    the front's scenario; ``plant_flags`` are the plant's flags as given (``--preset NAME``)."""
    words = ["dipcontrol", "run", "--controller-file", str(tuned), *plant_flags]
    if u_max is not None:
        words += ["--u-max", f"{u_max:g}"]
    if t_final != 10.0:
        words += ["--t-final", f"{t_final:g}"]
    return shlex.join(words)


@dataclass(frozen=True, eq=False)
class FrontRun:
    """A front written to its folder: the ``result``, the picked ``row`` (0-based) by ``pick``,
    the ``reproduce`` command of that point, the ``document`` (result.json) and ``out_dir``."""

    result: ParetoResult
    row: int
    pick: str
    reproduce: str
    document: dict[str, Any]
    out_dir: Path


def run_front(
    out_dir: str | Path,
    *,
    objectives: str = DEFAULT_OBJECTIVES,
    pick: str = "knee",
    params: Params | None = None,
    plant_flags: Sequence[str] = (),
    force: bool = False,
    command: str | None = None,
    progress: Callable[[Any], None] | None = None,
    **options: Any,
) -> FrontRun:
    """Search the front (:func:`dipcontrol.tuning.pareto.pareto_front` of ``objectives``, comma
    separated, with ``options``) and write ``pareto.csv`` (one row per point), ``pareto.png``
    (pairwise scatter with the paper's designs), ``result.json``, ``history.csv``,
    ``tuned.toml`` (the ``pick`` point as a ``[controller]`` table whose name says which point
    of which front it is), ``inputs.toml`` and ``report.html`` into ``out_dir``.
    """
    names = parse_objectives(objectives)
    pick = check_pick(pick, names)
    out_dir = check_out_dir(out_dir, force)
    params = params if params is not None else Params()
    result = pareto_front(names, params=params, progress=progress, **options)
    row = result.pick(pick)
    spec = result.controller_spec(row, pick)
    reproduce = reproduce_command(out_dir / "tuned.toml", plant_flags, result.u_max, result.t_final)
    document = {
        **result.to_dict(),
        "kind": "front",
        "status": "found" if result.size else "empty",
        "pick": {
            "spec": pick,
            "point": row + 1,
            "controller": spec,
            "values": result.point(row),
            "reproduce": reproduce,
        },
        "command": command,
    }
    header = "".join(
        f"# {line}\n"
        for line in (
            command or "dipcontrol tune --method nsga2",
            f"{spec['name']}: "
            + ", ".join(f"{c} = {document['pick']['values'][c]:.6g}" for c in result.columns),
            f"reproduce: {reproduce}",
        )
    )
    tilts = options.pop("tilts", None)
    resolved = {
        "objectives": list(names),
        "pick": pick,
        **options,
        "tilts_deg": None if tilts is None else np.rad2deg(tilts),
    }
    inputs = inputs_toml("front", resolved, params, comment=command or "")
    from dipcontrol.viz.plots import plot_pareto, save_figure

    labels = [FRONT_OBJECTIVES[n].label for n in names]
    designs = {
        name: [d["values"].get(FRONT_OBJECTIVES[n].column, np.nan) for n in names]
        for name, d in result.designs.items()
    }
    limit = f", |u| <= {result.u_max:g} N)" if result.u_max else ")"
    with write_results(out_dir, kind="front", document=document, inputs=inputs, force=force) as tmp:
        (tmp / "tuned.toml").write_text(header + tomli_w.dumps({"controller": spec}), encoding="utf-8")
        (tmp / "pareto.csv").write_text(result.csv_text(), encoding="utf-8")
        (tmp / "history.csv").write_text(
            "generation,evaluations,front_size\n"
            + "".join(f"{int(g)},{int(e)},{int(m)}\n" for g, e, m in result.history),
            encoding="utf-8",
        )
        title = f"NSGA-II front ({result.space} space{limit}"
        save_figure(plot_pareto(result.values, labels, designs, picked=row, title=title), tmp / "pareto")
    return FrontRun(result, row, pick, reproduce, document, out_dir)
