"""Arguments and helpers shared by several commands.

Each option group shared by commands is defined here once, with its parsing and validation:
``--preset | --params | --mjcf`` (:func:`add_plant_arguments`), ``--controller |
--controller-file`` (:func:`add_controller_arguments`), ``--out/--force/--json``
(:func:`add_output_arguments`), the rig effects (:func:`add_rig_arguments`), the limits
``--u-max/--x-max`` (:func:`add_limit_arguments`) and ``--format png,svg``
(:func:`add_format_argument`).
"""

from __future__ import annotations

import argparse
import shlex
from typing import Any

import numpy as np

from dipcontrol.control.presets import CONTROLLER_PRESETS
from dipcontrol.formats import dumps
from dipcontrol.io.controller_spec import controller_table
from dipcontrol.io.scenario import read_toml
from dipcontrol.model.params import Params
from dipcontrol.sim.outcome import SETTLING_DEFINITIONS
from dipcontrol.sim.rig import RigEffects

__all__ = [
    "FIGURE_FORMATS",
    "NMPC_NAME",
    "RIG_FLAGS",
    "add_controller_arguments",
    "add_format_argument",
    "add_limit_arguments",
    "add_output_arguments",
    "add_plant_arguments",
    "add_rig_arguments",
    "command_line",
    "controller_from_args",
    "dumps",
    "effects_from_args",
    "fmt_num",
    "format_matrix",
    "params_from_args",
    "plant_flags",
    "signal_table",
]

FIGURE_FORMATS = ("png", "svg")
"""Image formats of ``--format``."""
NMPC_NAME = "nmpc"
"""``--controller nmpc``: the nonlinear MPC with its defaults (:class:`dipcontrol.control.nmpc.NMPC`; its
options through ``--controller-file`` with a ``type = "nmpc"`` table)."""


def add_plant_arguments(parser: argparse.ArgumentParser) -> None:
    """``--preset NAME | --params FILE.toml | --mjcf FILE.xml`` (a MuJoCo model, read by
    :func:`dipcontrol.interop.mujoco.params_from_model`)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--preset",
        metavar="NAME",
        help=f"parameter preset: {', '.join(Params.presets())} (default habib-ayankoso)",
    )
    group.add_argument("--params", metavar="FILE", help="TOML file with the parameters")
    group.add_argument(
        "--mjcf",
        metavar="FILE",
        help="MuJoCo model (MJCF XML) of a cart with hinged links; needs the mujoco extra",
    )


def params_from_args(args: argparse.Namespace) -> Params:
    """The Params that ``--preset``, ``--params`` or ``--mjcf`` select (default habib-ayankoso).

    Any number of links; a stage that handles the double only refuses others itself, in one
    line.
    """
    if getattr(args, "mjcf", None):
        from dipcontrol.interop.mujoco import params_from_file

        return params_from_file(args.mjcf)
    if getattr(args, "params", None):
        return Params.from_toml(args.params)
    return Params.preset(args.preset or "habib-ayankoso")


def plant_flags(args: argparse.Namespace) -> list[str]:
    """The plant flags as given (``["--preset", NAME]`` ...), for a command that reproduces a result."""
    return [
        word
        for flag in ("preset", "params", "mjcf")
        if getattr(args, flag, None)
        for word in (f"--{flag}", getattr(args, flag))
    ]


def add_output_arguments(
    parser: argparse.ArgumentParser, default: str | None, json_help: str = "print one JSON object"
) -> None:
    """``--out DIR``, ``--force`` and ``--json``; ``default`` is the folder name after
    ``runs/<time>-`` without ``--out`` (None: nothing is written without ``--out``)."""
    where = f"default runs/<time>-{default}" if default else "none without it"
    parser.add_argument("--out", metavar="DIR", help=f"results folder ({where})")
    parser.add_argument("--force", action="store_true", help="replace a non-empty --out (its old files go)")
    parser.add_argument("--json", action="store_true", help=json_help)


RIG_FLAGS: dict[str, dict[str, Any]] = {
    "sample_time": {"type": float, "metavar": "S", "help": "controller period (ZOH), s"},
    "noise_std": {
        "type": float,
        "nargs": "+",
        "metavar": "STD",
        "help": "sensor noise std on x (m) and on each angle theta1 .. thetaN (rad): N + 1 numbers",
    },
    "counts_per_rev": {"type": int, "metavar": "N", "help": "angle encoder counts per rev"},
    "cart_resolution": {"type": float, "metavar": "M", "help": "cart encoder m per count"},
    "delay": {"type": float, "metavar": "S", "help": "computation delay, s"},
    "actuator_tau": {"type": float, "metavar": "S", "help": "actuator lag time constant, s"},
}
"""The rig-effect flags: dest -> (add_argument keywords). Commands take a subset."""


def add_rig_arguments(
    parser: argparse.ArgumentParser,
    names: tuple[str, ...],
    title: str,
    defaults: dict[str, Any] | None = None,
) -> None:
    """The rig-effect flags ``names`` (keys of :data:`RIG_FLAGS`, e.g. ``--sample-time``) in a
    group ``title``; ``defaults`` maps a dest to its default (else None: off)."""
    group = parser.add_argument_group(title)
    for name in names:
        default = (defaults or {}).get(name)
        options = dict(RIG_FLAGS[name])
        if default is not None:
            options["help"] += f" (default {default:g})"
        group.add_argument("--" + name.replace("_", "-"), default=default, **options)
    return group


def effects_from_args(args: argparse.Namespace) -> RigEffects:
    """The rig effects of the parsed :data:`RIG_FLAGS` a command has, built once (unset: off)."""
    given = {k: getattr(args, k) for k in RIG_FLAGS if getattr(args, k, None) is not None}
    if "noise_std" in given:
        given["noise_std"] = tuple(given["noise_std"])
    return RigEffects(**given)


def add_limit_arguments(
    parser: argparse.ArgumentParser, x_max: bool = True, u_help: str = "", x_help: str = ""
) -> None:
    """``--u-max N`` (force limit) and, if ``x_max``, ``--x-max M`` (track half-length), both
    None unless given; ``u_help`` / ``x_help`` are appended to their help (a command's default)."""
    parser.add_argument("--u-max", type=float, metavar="N", help=f"force limit |u| <= N{u_help}")
    if x_max:
        parser.add_argument("--x-max", type=float, metavar="M", help=f"track half-length |x| <= M{x_help}")


def add_controller_arguments(parser: argparse.ArgumentParser, default: str | None) -> None:
    """``--controller NAME | --controller-file FILE``; ``default`` is the preset used without
    either (None: the command has its own, e.g. the scenario file's)."""
    group = parser.add_mutually_exclusive_group()
    shown = f" (default {default})" if default else " (default: the scenario's, else report)"
    group.add_argument(
        "--controller",
        metavar="NAME",
        type=_controller_name,
        help=f"controller preset: {', '.join(CONTROLLER_PRESETS)}, or {NMPC_NAME} "
        f"(nonlinear MPC, limits from --u-max/--x-max){shown}",
    )
    group.add_argument(
        "--controller-file",
        metavar="FILE",
        help="TOML file with a [controller] table (e.g. tune's tuned.toml)",
    )
    parser.set_defaults(controller_default=default)


def _controller_name(name: str) -> str:
    if name not in CONTROLLER_PRESETS and name != NMPC_NAME:
        raise argparse.ArgumentTypeError(
            f"unknown controller {name!r}; known: {', '.join(CONTROLLER_PRESETS)}, {NMPC_NAME}"
        )
    return name


def controller_from_args(args: argparse.Namespace) -> dict[str, Any] | None:
    """The ``[controller]`` table the flags select: the table of ``--controller-file``,
    ``{"preset": NAME}`` for ``--controller NAME`` (``{"type": "nmpc"}`` for nmpc), else the
    command's default (None if none)."""
    if args.controller_file:
        return controller_table(read_toml(args.controller_file, "controller file"))
    name = args.controller or args.controller_default
    if name == NMPC_NAME:
        return {"type": "nmpc", "name": NMPC_NAME}
    return None if name is None else {"preset": name}


def add_format_argument(parser: argparse.ArgumentParser) -> None:
    """``--format png,svg``: ``args.format`` is a tuple of :data:`FIGURE_FORMATS`."""
    parser.add_argument(
        "--format",
        type=_formats,
        default="png",
        metavar="png,svg",
        help="plot formats, comma-separated: png, svg or png,svg (default png)",
    )


def _formats(text: str) -> tuple[str, ...]:
    formats = tuple(dict.fromkeys(f.strip() for f in text.split(",") if f.strip()))
    if not formats or set(formats) - set(FIGURE_FORMATS):
        raise argparse.ArgumentTypeError(f"takes png and/or svg (comma-separated), got {text!r}")
    return formats


def command_line(args: argparse.Namespace) -> str | None:
    """The command as given to :func:`dipcontrol.cli.main` (its ``argv``, shell-quoted), for
    the files that record it; None when the handler was called without ``main``."""
    argv = getattr(args, "argv", None)
    return None if argv is None else "dipcontrol " + shlex.join(argv)


def format_matrix(name: str, a: np.ndarray, digits: int = 4) -> str:
    """A labelled, right-aligned text block of a 2-D array."""
    rows = [[f"{v:.{digits}f}" for v in row] for row in np.atleast_2d(a)]
    width = max(len(c) for r in rows for c in r)
    body = "\n".join("  [" + " ".join(c.rjust(width) for c in r) + "]" for r in rows)
    return f"{name} =\n{body}"


def fmt_num(v: Any, digits: int = 4) -> str:
    """A number with ``digits`` decimals, or "n/a" for None / NaN."""
    return "n/a" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def signal_table(signals: dict[str, dict[str, Any]]) -> list[str]:
    """Lines of the per-signal metrics table (and the paper's values when the rows have them)."""
    with_paper = any(row.get("paper") for row in signals.values())
    paper_head = f"{'paper Tr/Ts/PA':>26}" if with_paper else ""
    lines = [
        f"{'signal':<8}{'rise (s)':>10}{'Ts stepinfo':>12}{'Ts band':>10}{'peak':>10}"
        f"{'ss error':>10}{paper_head}  Table II"
    ]
    for name, row in signals.items():
        paper = row.get("paper")
        ptxt = (
            ("/".join(f"{paper[k]:g}" for k in ("rise_time", "settling_time", "peak")) if paper else "-")
            if with_paper
            else ""
        )
        verdict = ", ".join(f"{k}: {'pass' if ok else 'FAIL'}" for k, ok in row["requirements"].items())
        lines.append(
            f"{name:<8}{fmt_num(row['rise_time']):>10}{fmt_num(row['settling_time']):>12}"
            f"{fmt_num(row.get('band_settling_time')):>10}{fmt_num(row['peak']):>10}"
            f"{fmt_num(row['steady_state_error']):>10}"
            f"{ptxt:>{26 if with_paper else 0}}  {verdict}"
        )
    lines.append(f"settling time Ts, {SETTLING_DEFINITIONS['stepinfo']}; {SETTLING_DEFINITIONS['band']}")
    return lines
