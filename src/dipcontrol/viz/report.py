"""Self-contained HTML report of a results folder (``report.html``), built from its files alone.

:func:`build_report` reads what a command wrote into a results folder (the document
``metrics.json`` or ``result.json``, whose ``kind`` says which command, the resolved inputs,
``trajectory.csv``, the ``*.png`` / ``*.svg`` plots and ``animation.gif``) and writes one HTML
file that needs nothing else (:mod:`.html`: ``data:`` URIs, inline CSS, no script, a
Content-Security-Policy). Nothing is simulated; every piece of text from the inputs is escaped.

Every kind's page has the same frame: the title, a subtitle from the resolved inputs, the
status word and the kind's key numbers, its figures, then the rest folded in ``<details>``.
This module holds the run's page and the dispatch; :mod:`.report_kinds` the other kinds'.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dipcontrol.errors import DipcontrolError
from dipcontrol.tuning.pareto import FRONT_POINT_PREFIX
from dipcontrol.viz import report_kinds, sections
from dipcontrol.viz.html import (
    as_dict,
    badge,
    definition_list,
    details,
    escape,
    matrix_rows,
    number,
    page,
    poles_text,
    state_labels,
    status_line,
    table,
)

__all__ = ["build_report", "render_report"]


def _status(metrics: dict[str, Any]) -> str:
    """The status line: how the run ended, whether the requirements are met, and why."""
    req = metrics.get("requirements_pass")
    extra = ""
    if isinstance(req, bool):
        extra = badge("requirements met" if req else "requirements not met", "ok" if req else "bad")
    event = f" at {number(metrics['t_event'])} s" if metrics.get("t_event") is not None else ""
    return status_line(metrics.get("status", "unknown"), metrics.get("message"), extra, event)


def _controller(metrics: dict[str, Any]) -> str:
    ctrl = as_dict(metrics.get("controller"))
    items = [(k, escape(ctrl[k])) for k in ("type", "name", "sample_time") if ctrl.get(k) is not None]
    name = str(ctrl.get("name", ""))
    if name.startswith(FRONT_POINT_PREFIX):
        items.append(
            (
                "Pareto front",
                escape(
                    "a point of a Pareto front written by `dipcontrol tune --method nsga2` "
                    f"({name[len('pareto ') :]}); the row of that number in the front's pareto.csv "
                    "gives the values the search predicted (batch RK4, 1 ms; settling by the band "
                    "definition)"
                ),
            )
        )
    out = definition_list(items) if items else ""
    if matrix_rows(ctrl.get("K")):
        gain = matrix_rows(ctrl["K"])
        out += "<h3>Gain K (u = −K (x − x_ref))</h3>" + table(gain, state_labels(len(gain[0])))
    if matrix_rows(ctrl.get("Q")):
        rows = matrix_rows(ctrl["Q"])
        labels = state_labels(len(rows)) if len(rows) == len(rows[0]) > 1 else None
        out += "<h3>Q</h3>" + table(rows, labels, labels)
    if matrix_rows(ctrl.get("R")):
        out += "<h3>R</h3>" + table(matrix_rows(ctrl["R"]))
    out += f"<h3>Closed-loop poles</h3><p>{poles_text(metrics.get('closed_loop_poles'))}</p>"
    solve = as_dict(metrics.get("solve_time"))
    if solve:  # an optimising controller: its per-step solve times against its period
        out += "<h3>Solve time per step (ms)</h3>" + table(
            [
                [
                    solve.get(k)
                    for k in (
                        "median_ms",
                        "p95_ms",
                        "max_ms",
                        "sample_time_ms",
                        "steps",
                        "over_period",
                        "fallbacks",
                    )
                ]
            ],
            header=["median", "p95", "max", "sample period", "steps", "over the period", "fallbacks"],
        )
    return out


def _linear_model(metrics: dict[str, Any]) -> str:
    lin = as_dict(metrics.get("linear_model"))
    if not lin:
        return '<p class="sub">No linear model in metrics.json.</p>'
    out = ""
    for key in ("A", "B"):
        rows = matrix_rows(lin.get(key))
        if rows:
            labels = state_labels(len(rows)) if len(rows) % 2 == 0 and len(rows) >= 4 else None
            header = labels if key == "A" else None
            out += f"<h3>{key}</h3>" + table(rows, header, labels)
    return out + f"<h3>Open-loop poles</h3><p>{poles_text(lin.get('poles'))}</p>"


def _run_page(folder: Path, metrics: dict[str, Any], name: str) -> tuple[str, str, str]:
    """Title, subtitle and body of a run folder's report."""
    title = metrics.get("scenario") or name
    ctrl = as_dict(metrics.get("controller")).get("name", "?")
    links = sections.link_count(metrics)
    model = f"{links} link{'s' if links != 1 else ''}, " if links else ""
    subtitle = f"dipcontrol run report · {model}{metrics.get('plant', '?')} plant, controller {ctrl}"
    plots = sections.plots(folder)
    folded = [
        ("Other plots", sections.figures([p for p in plots if p.stem != "states"])),
        ("Scenario and parameters", sections.scenario(sections.read_toml(folder / "scenario.toml"))),
        ("Controller", _controller(metrics)),
        ("Linear model (A, B)", _linear_model(metrics)),
        ("Trajectory", sections.trajectory(folder / "trajectory.csv")),
        ("Reproduce this run", sections.reproduce(metrics)),
        ("Versions", sections.versions(metrics)),
    ]
    # what a reader wants first: the status, the run itself, the headline numbers; then the rest
    body = (
        f"{_status(metrics)}"
        f"<section><h2>The run</h2>{sections.the_run(folder, plots)}</section>"
        f"<section><h2>Headline metrics</h2>{sections.headline(metrics)}</section>" + details(folded)
    )
    return title, subtitle, body


# ---------------------------------------------------------------------- public API
def render_report(run_dir: str | Path, name: str | None = None) -> str:
    """The report of a results folder as one HTML document (see the module docstring).

    Parameters
    ----------
    run_dir : the folder (a run's, a swing-up's, a tuning's, a front's or an analysis's)
    name : the results folder's name for the title (default ``run_dir``'s own name; the
        writer passes the final name while it builds the report in its staging folder)
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise DipcontrolError(f"run folder {run_dir} does not exist or is not a folder")
    doc = sections.read_document(run_dir)
    name = name or run_dir.resolve().name
    kind = doc.get("kind", "run")
    if kind == "run":
        title, subtitle, body = _run_page(run_dir, doc, name)
    elif kind in report_kinds.PAGES:
        scenario = doc.get("scenario")  # the scenario's name where the document has one
        title = scenario if isinstance(scenario, str) and scenario else name
        subtitle, body = report_kinds.PAGES[kind](run_dir, doc)
    else:
        raise DipcontrolError(f"{run_dir} holds results of unknown kind {kind!r}")
    return page(str(title), subtitle, body)


def build_report(run_dir: str | Path, name: str | None = None) -> Path:
    """Write ``run_dir/report.html`` from the folder's files (no simulation); returns its path.

    Parameters
    ----------
    run_dir : folder holding at least ``metrics.json`` or ``result.json``; the resolved inputs,
        ``trajectory.csv``, ``*.png`` / ``*.svg`` plots and ``animation.gif`` are included
        when present
    name : the title's folder name (see :func:`render_report`)
    """
    path = Path(run_dir) / "report.html"
    text = render_report(run_dir, name)
    path.write_text(text, encoding="utf-8")
    return path
