"""Arguments and helpers shared by several commands."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from dipcontrol.metrics import SETTLING_DEFINITIONS
from dipcontrol.params import Params
from dipcontrol.serialization import dumps

__all__ = ["add_plant_arguments", "dumps", "fmt_num", "format_matrix", "params_from_args",
           "signal_table"]


def add_plant_arguments(parser: argparse.ArgumentParser) -> None:
    """``--preset NAME | --params FILE.toml``."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--preset", metavar="NAME",
                       help=f"parameter preset: {', '.join(Params.presets())} "
                            "(default habib-ayankoso)")
    group.add_argument("--params", metavar="FILE", help="TOML file with the parameters")


def params_from_args(args: argparse.Namespace) -> Params:
    if getattr(args, "params", None):
        return Params.from_toml(args.params)
    return Params.preset(args.preset or "habib-ayankoso")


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
    lines = [f"{'signal':<8}{'rise (s)':>10}{'settle (s)':>12}{'band (s)':>10}{'peak':>10}"
             f"{'ss error':>10}{paper_head}  Table II"]
    for name, row in signals.items():
        paper = row.get("paper")
        ptxt = ("/".join(f"{paper[k]:g}" for k in ("rise_time", "settling_time", "peak"))
                if paper else "-") if with_paper else ""
        verdict = ", ".join(f"{k}: {'pass' if ok else 'FAIL'}" for k, ok in row["requirements"].items())
        lines.append(f"{name:<8}{fmt_num(row['rise_time']):>10}{fmt_num(row['settling_time']):>12}"
                     f"{fmt_num(row.get('band_settling_time')):>10}{fmt_num(row['peak']):>10}"
                     f"{fmt_num(row['steady_state_error']):>10}"
                     f"{ptxt:>{26 if with_paper else 0}}  {verdict}")
    lines.append(f"settle = {SETTLING_DEFINITIONS['stepinfo']}; band = {SETTLING_DEFINITIONS['band']}")
    return lines
