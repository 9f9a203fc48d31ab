"""Tune the LQR weights (GA/PSO) and write the tune results folder (``dipcontrol tune``)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from dipcontrol.errors import ConfigError
from dipcontrol.io.results import check_out_dir, inputs_toml, write_results
from dipcontrol.model.params import Params
from dipcontrol.tuning.objectives import ROA_TILTS
from dipcontrol.tuning.search import TuneResult, paper_weights_status, tune

__all__ = ["TuneRun", "history_csv", "roa_tilts", "run_tune"]


def roa_tilts(tilt_max: float | None, tilt_step: float | None, roa: bool) -> np.ndarray | None:
    """The equal tilts (rad) a roa score tries: ``tilt_step``, 2 ``tilt_step``, ... up to
    ``tilt_max`` (deg; each None for the default), or None when neither is given.

    ``roa`` says whether the search scores a region of attraction at all (else the tilts are
    refused)."""
    if tilt_max is None and tilt_step is None:
        return None
    if not roa:
        raise ConfigError("--tilt-max and --tilt-step go with --objective roa or --objectives ...,roa")
    top = ROA_TILTS[-1] if tilt_max is None else np.deg2rad(tilt_max)
    step = ROA_TILTS[0] if tilt_step is None else np.deg2rad(tilt_step)
    if not (np.isfinite(step) and step > 0 and np.isfinite(top) and top >= step):
        raise ConfigError(
            f"--tilt-step must be > 0 deg and --tilt-max at least one step, got "
            f"{np.rad2deg(step):g} and {np.rad2deg(top):g} deg"
        )
    if top / step > 10_000:
        raise ConfigError("--tilt-max / --tilt-step gives more than 10000 tilts; use a larger step")
    return step * np.arange(1, int(np.floor(top / step + 1e-9)) + 1)


def history_csv(result: TuneResult) -> str:
    """``history.csv``: the best objective value after each generation."""
    rows = "".join(f"{int(g)},{best:.17g}\n" for g, best in result.history)
    return "generation,best\n" + rows


@dataclass(frozen=True, eq=False)
class TuneRun:
    """A tuning written to its folder: the ``result``, the ``paper`` weights' nonlinear
    statuses, the ``document`` (result.json) and ``out_dir``."""

    result: TuneResult
    paper: dict[str, str]
    document: dict[str, Any]
    out_dir: Path


def run_tune(
    out_dir: str | Path,
    *,
    method: str = "pso",
    params: Params | None = None,
    force: bool = False,
    command: str | None = None,
    progress: Callable[[Any], None] | None = None,
    **options: Any,
) -> TuneRun:
    """Search the LQR weights (:func:`dipcontrol.tuning.search.tune` with ``options``), check the
    paper's weights on the nonlinear plant and write ``tuned.toml`` (a ``[controller]`` table for
    ``dipcontrol run --controller-file``), ``history.csv``, ``convergence.png``,
    ``result.json``, ``inputs.toml`` and ``report.html`` into ``out_dir``.

    ``command`` is recorded in result.json and as the first line of tuned.toml.
    """
    out_dir = check_out_dir(out_dir, force)
    params = params if params is not None else Params()
    options.setdefault("objective", "j_optim")
    result = tune(method, progress=progress, params=params, **options)
    start = time.perf_counter()
    paper = paper_weights_status(
        u_max=options.get("u_max"), params=params, t_final=options.get("t_final", 10.0)
    )
    document = {
        **result.to_dict(),
        "kind": "tune",
        "status": result.nonlinear_status,
        "paper_weights_nonlinear_status": paper,
        "command": command,
    }
    # the checks of the paper's weights are checks too: seconds stays the search alone
    document["check_seconds"] = result.check_seconds + time.perf_counter() - start
    tilts = options.pop("tilts", None)
    resolved = {
        "method": method,
        **options,
        "plant": result.plant,
        "tilts_deg": None if tilts is None else np.rad2deg(tilts),
    }
    inputs = inputs_toml("tune", resolved, params, comment=command or "")
    from dipcontrol.viz.plots import plot_convergence, save_figure

    with write_results(out_dir, kind="tune", document=document, inputs=inputs, force=force) as tmp:
        header = f"# {command}\n" if command else ""
        spec = tomli_w.dumps({"controller": result.controller_spec()})
        (tmp / "tuned.toml").write_text(header + spec, encoding="utf-8")
        (tmp / "history.csv").write_text(history_csv(result), encoding="utf-8")
        fig = plot_convergence({f"{result.method} ({result.objective})": result.history[:, 1]})
        save_figure(fig, tmp / "convergence")
    return TuneRun(result, paper, document, out_dir)
