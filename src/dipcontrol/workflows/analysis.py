"""Region of attraction and Monte Carlo robustness, and their results folder (``dipcontrol analyze``).

``analyze roa`` of a controller that is no affine state-feedback law (an NMPC, which solves an
optimisation each sample; an LQG) cannot use the batch grid (the compiled kernel runs linear
feedback laws): :func:`exact_roa` bisects the largest recovered equal tilt with the exact
simulator, one closed loop per tested tilt,
and says how many runs and seconds that took.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dipcontrol.control.contract import Controller
from dipcontrol.control.presets import CONTROLLER_PRESETS, paper_setpoint
from dipcontrol.errors import ConfigError
from dipcontrol.io.controller_spec import build_controller
from dipcontrol.io.results import check_out_dir, inputs_toml, write_results
from dipcontrol.model.params import Params
from dipcontrol.model.plant import plant_for
from dipcontrol.sim.rig import RigEffects, effects_with_loose

__all__ = ["ANALYSES", "NMPC_TILT_TOL_DEG", "Analysis", "analysis_controllers", "analyze", "exact_roa"]

ANALYSES = ("roa", "robustness")
"""The analyses."""
NMPC_TILT_TOL_DEG = 0.05
"""Tolerance (deg) of the exact equal-tilt bisection (each step is one closed loop)."""


@dataclass(frozen=True, eq=False)
class Analysis:
    """An analysis: its ``results`` (one JSON-ready dict per controller; a roa ranking
    largest equal tilt first), the ``document`` (result.json) and ``out_dir`` (None: not written)."""

    results: list[dict[str, Any]]
    document: dict[str, Any]
    out_dir: Path | None


def analysis_controllers(
    what: str,
    params: Params,
    spec: dict[str, Any] | None,
    compare: Sequence[str] | None = None,
    limits: tuple[float | None, float | None] = (None, None),
) -> list[Controller]:
    """The controllers to analyse: the presets ``compare`` (roa only), else the one ``spec``
    (a ``[controller]`` table) designed on the upright linearisation with ``limits``."""
    if what not in ANALYSES:
        raise ConfigError(f"unknown analysis {what!r}; known: {', '.join(ANALYSES)}")
    lin = plant_for(params).linearize()
    x_ref = paper_setpoint(params.n_links) * (what != "roa")  # roa balances at x = 0
    if compare is not None:
        if what != "roa":
            raise ConfigError("--compare goes with analyze roa")
        unknown = [n for n in compare if n not in CONTROLLER_PRESETS]
        if unknown or not compare:
            raise ConfigError(
                f"unknown controller(s) {', '.join(unknown) or '(none)'} in --compare; "
                f"known: {', '.join(CONTROLLER_PRESETS)}"
            )
        return [build_controller({"preset": n}, lin, x_ref=x_ref) for n in compare]
    ctrl = build_controller(spec, lin, x_ref=x_ref, limits=limits)
    if ctrl.estimator is not None:
        raise ConfigError("analyze needs a state-feedback controller (not an LQG)")
    return [ctrl]


def _status(what: str, results: list[dict[str, Any]]) -> tuple[str, str]:
    """The status word and message of an analysis (its best controller)."""
    if what == "roa":
        best = max(r["max_equal_tilt_deg"] for r in results)
        word = "recovered" if best > 0 else "not_recovered"
        return word, f"largest equal tilt recovered {best:.2f} deg"
    rate = max(r["success_rate"] for r in results)
    word = "recovered" if rate == 1 else "partly_recovered" if rate > 0 else "not_recovered"
    return word, f"{rate:.1%} of the plants recovered"


def _write(
    what: str,
    out_dir: Path | None,
    force: bool,
    results: list[dict[str, Any]],
    figures: list[tuple[str, Any]],
    inputs: dict[str, Any],
    params: Params,
    command: str | None,
) -> Analysis:
    """The document and, with ``out_dir``, the folder: per controller ``<what>-<name>.json``
    (and ``.png``), then result.json, inputs.toml and report.html."""
    status, message = _status(what, results)
    document = {
        "analysis": what,
        "status": status,
        "message": message,
        "results": results,
        "command": command,
    }
    if out_dir is not None:
        from dipcontrol.formats import dumps
        from dipcontrol.viz.plots import save_figure

        toml = inputs_toml("analysis", {"analysis": what, **inputs}, params, comment=command or "")
        with write_results(out_dir, kind="analysis", document=document, inputs=toml, force=force) as tmp:
            for result, (stem, fig) in zip(results, figures, strict=True):
                if fig is not None:
                    save_figure(fig, tmp / stem)
                (tmp / f"{stem}.json").write_text(dumps(result), encoding="utf-8")
    if what == "roa":
        results = sorted(results, key=lambda r: -r["max_equal_tilt_deg"])
    return Analysis(results, document, out_dir)


def analyze(
    what: str,
    params: Params,
    controllers: Sequence[Controller],
    out_dir: str | Path | None = None,
    *,
    force: bool = False,
    command: str | None = None,
    grid: int = 101,
    max_angle: float = 30.0,
    t_final: float | None = None,
    u_max: float | None = None,
    x_max: float | None = None,
    samples: int = 1000,
    spread: float = 5.0,
    seed: int = 0,
    effects: RigEffects | None = None,
    **deprecated: Any,
) -> Analysis:
    """The region of attraction (``what = "roa"``: a ``grid`` x ``grid`` of tilts within
    +-``max_angle`` deg, ``t_final`` default 10 s) or the Monte Carlo robustness (``samples``
    plants with errors uniform in +-``spread`` %, ``t_final`` default 5 s, under the rig
    ``effects``) of each controller; written to ``out_dir`` when given. A controller with no
    batch law (its contract's ``linear_law()`` is None: an NMPC, an LQG) goes to
    :func:`exact_roa`. The loose ``sample_time``, ``noise_std`` and ``delay`` of the previous
    release are deprecated (a :class:`DeprecationWarning`)."""
    effects = effects_with_loose("analyze", effects, deprecated, ("sample_time", "noise_std", "delay"))
    effects = RigEffects() if effects is None else effects
    if controllers[0].linear_law() is None:
        return exact_roa(
            what,
            params,
            controllers[0],
            out_dir,
            force=force,
            command=command,
            t_final=t_final,
            u_max=u_max,
            x_max=x_max,
        )
    from dipcontrol.analysis import robustness
    from dipcontrol.viz import plots

    out = check_out_dir(out_dir, force) if out_dir is not None else None
    if what == "robustness" and not 0 <= spread < 100:
        raise ConfigError(f"--spread is a percentage in [0, 100), got {spread}")
    limits = {"u_max": u_max, "x_max": x_max}
    if what == "roa":
        inputs = {"grid": grid, "max_angle": max_angle, "t_final": t_final or 10.0, **limits}
    else:
        inputs = {"samples": samples, "spread": spread, "seed": seed, "t_final": t_final or 5.0, **limits}
        noise_std = None if effects.noise_std is None else list(effects.noise_std)
        inputs.update(sample_time=effects.sample_time, noise_std=noise_std, delay=effects.delay)
    results, figures = [], []
    for ctrl in controllers:
        if what == "roa":
            res = robustness.region_of_attraction(
                params, ctrl, grid=grid, max_angle_deg=max_angle, t_final=inputs["t_final"], **limits
            )
            fig = plots.plot_roa(res)
        else:
            res = robustness.monte_carlo(
                params,
                ctrl,
                samples=samples,
                spread=spread / 100,
                seed=seed,
                t_final=inputs["t_final"],
                effects=effects,
                **limits,
            )
            fig = plots.plot_monte_carlo(res)
        results.append(res.to_dict())
        figures.append((f"{what}-{ctrl.name}", fig))
    inputs["controllers"] = [c.name for c in controllers]
    return _write(what, out, force, results, figures, inputs, params, command)


def exact_roa(
    what: str,
    params: Params,
    ctrl: Controller,
    out_dir: str | Path | None = None,
    *,
    force: bool = False,
    command: str | None = None,
    t_final: float | None = None,
    u_max: float | None = None,
    x_max: float | None = None,
) -> Analysis:
    """The region of attraction of a controller the batch kernel cannot run: the exact
    bisection of the largest equal tilt (see the module docstring), to
    :data:`NMPC_TILT_TOL_DEG`, simulated under ``u_max`` (N) and ``x_max`` (m) (None: no limit)."""
    from dipcontrol.analysis.equal_tilt import equal_tilt_by_bisection

    if what != "roa":
        raise ConfigError(
            f"analyze robustness runs the batch kernel, which cannot run {ctrl.name} (no linear law); "
            "use analyze roa, or dipcontrol run with [rig] effects"
        )
    out = check_out_dir(out_dir, force) if out_dir is not None else None
    t_final = t_final or 10.0
    clock = time.perf_counter()
    tilt, runs = equal_tilt_by_bisection(params, ctrl, t_final, u_max, x_max, tol_deg=NMPC_TILT_TOL_DEG)
    result = {
        "controller": ctrl.name,
        "u_max": u_max,
        "x_max": x_max,
        "max_equal_tilt_deg": tilt,
        "method": "exact bisection (DOP853, one closed loop per tilt; the batch grid does not apply)",
        "tol_deg": NMPC_TILT_TOL_DEG,
        "runs": runs,
        "t_final": t_final,
        "seconds": time.perf_counter() - clock,
        "design": ctrl.describe(),
    }
    result["design"].pop("solve_times", None)
    inputs = {"controllers": [ctrl.name], "t_final": t_final, "u_max": u_max, "x_max": x_max}
    return _write("roa", out, force, [result], [(f"roa-{ctrl.name}", None)], inputs, params, command)
