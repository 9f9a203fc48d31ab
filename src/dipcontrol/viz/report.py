"""Self-contained HTML report of a run folder (``report.html``), built from its files alone.

:func:`build_report` reads what ``dipcontrol run`` wrote into a run folder (``scenario.toml``,
``metrics.json``, ``trajectory.csv``, the ``*.png`` / ``*.svg`` plots and ``animation.gif``)
and writes one HTML file that needs nothing else: images are base64 ``data:`` URIs, the CSS is
an inline ``<style>``, there is no script and no external resource, and a
Content-Security-Policy ``<meta>`` makes a browser refuse any other load. Nothing is simulated.
Every piece of text from the inputs is escaped with :func:`html.escape`.

The page shows what a reader wants first, in this order: the status (how the run ended, the
requirements verdict and why), the run itself (the animation beside the states plot: the first
screen), the headline metrics (force, costs, the per-signal table), and then the rest folded in
``<details>``: the other plots, the scenario and parameters, the controller, the linear model,
the trajectory, the command that reproduces the run and the versions.

It is written with string templates rather than a template engine so that it needs only the
standard library and NumPy, and so that escaping is explicit at each insertion.
"""

from __future__ import annotations

import base64
import html
import importlib.metadata
import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dipcontrol import __version__
from dipcontrol.errors import DipcontrolError
from dipcontrol.sim.outcome import SETTLING_DEFINITIONS
from dipcontrol.tuning.pareto import FRONT_POINT_PREFIX

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

CSV_COLUMNS = ("t", "x", "xdot", "theta1", "theta1dot", "theta2", "theta2dot", "u")
STATE_LABELS = ("x", "ẋ", "θ1", "θ̇1", "θ2", "θ̇2")
#: Distributions whose versions are listed (dipcontrol's own from the package).
DEPENDENCIES = ("numpy", "scipy", "sympy", "control", "matplotlib", "pillow")
#: Plots listed first, in this order; any other plot follows alphabetically.
PLOT_ORDER = ("states", "velocities", "control", "energy", "solve_time")
IMAGE_TYPES = {".png": "image/png", ".svg": "image/svg+xml", ".gif": "image/gif"}
SIGNAL_UNITS = {"cart": "m", "theta1": "rad", "theta2": "rad"}
METRIC_COLUMNS = (
    ("rise_time", "rise time (s)"),
    ("settling_time", "settling time (s), stepinfo"),
    ("band_settling_time", "settling time (s), band"),
    ("peak", "peak"),
    ("overshoot", "overshoot (%)"),
    ("steady_state_error", "steady-state error"),
)

CSS = """
:root { --fg: #1f2328; --muted: #59636e; --line: #d1d9e0; --bg: #f6f8fa;
        --ok: #1a7f37; --ok-bg: #dafbe1; --bad: #cf222e; --bad-bg: #ffebe9;
        --warn: #9a6700; --warn-bg: #fff8c5; }
* { box-sizing: border-box; }
body { margin: 0 auto; max-width: 1100px; padding: 24px 32px 64px; color: var(--fg);
       font: 15px/1.5 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; }
h1 { font-size: 26px; margin: 0 0 4px; }
h2 { font-size: 19px; margin: 36px 0 10px; padding-bottom: 4px;
     border-bottom: 1px solid var(--line); }
h3 { font-size: 16px; margin: 18px 0 6px; }
p.sub { color: var(--muted); margin: 0 0 12px; }
table { border-collapse: collapse; margin: 6px 0 12px; font-variant-numeric: tabular-nums; }
th, td { border: 1px solid var(--line); padding: 3px 9px; text-align: right; }
th { background: var(--bg); font-weight: 600; }
td.name, th.name { text-align: left; white-space: nowrap; }
tr.paper td { color: var(--muted); font-style: italic; }
pre { background: var(--bg); border: 1px solid var(--line); border-radius: 6px;
      padding: 10px 12px; overflow-x: auto;
      font: 13px/1.45 ui-monospace, "SFMono-Regular", Menlo, Consolas, monospace; }
.badge { display: inline-block; border-radius: 12px; padding: 1px 10px; font-size: 13px;
         font-weight: 600; margin-right: 6px; }
.ok { color: var(--ok); background: var(--ok-bg); }
.bad { color: var(--bad); background: var(--bad-bg); }
.warn { color: var(--warn); background: var(--warn-bg); }
ul.req { list-style: none; padding: 0; margin: 0; text-align: left; }
figure { margin: 12px 0 24px; }
figure img { max-width: 100%; height: auto; border: 1px solid var(--line); border-radius: 4px; }
figcaption { color: var(--muted); font-size: 13px; }
.grid { display: grid; grid-template-columns: max-content 1fr; gap: 2px 16px; }
.grid dt { color: var(--muted); }
.grid dd { margin: 0; }
a.download { font-weight: 600; }
.status { font-size: 16px; margin: 10px 0 0; }
.hero { display: grid; grid-template-columns: 1fr 1fr; gap: 16px; align-items: start; }
.hero figure { margin: 0; }
.hero figure img { width: 100%; }
@media (max-width: 900px) { .hero { grid-template-columns: 1fr; } }
details { border: 1px solid var(--line); border-radius: 6px; padding: 4px 12px; margin: 8px 0; }
details > summary { cursor: pointer; font-weight: 600; font-size: 16px; padding: 4px 0; }
details[open] > summary { border-bottom: 1px solid var(--line); margin-bottom: 8px; }
"""

_CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"


def _e(value: Any) -> str:
    """HTML-escaped text of any value (quotes included, safe in attributes too)."""
    return html.escape(str(value), quote=True)


def _num(value: Any, digits: int = 4) -> str:
    """Escaped display of a number (``digits`` significant), a bool or anything else; — for None."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{digits}g}" if math.isfinite(value) else _e(value)
    return _e(value)


def _dict(value: Any) -> dict:
    return value if isinstance(value, dict) else {}


def _rows(value: Any) -> list[list[Any]]:
    """A JSON matrix as a list of rows (a flat list is one row); [] when it is not one."""
    if not isinstance(value, list) or not value:
        return []
    if not isinstance(value[0], list):
        return [value]
    return [r if isinstance(r, list) else [r] for r in value]


def _table(
    rows: Iterable[Sequence[Any]],
    header: Sequence[str] | None = None,
    row_labels: Sequence[str] | None = None,
) -> str:
    """``<table>`` of numbers (formatted by :func:`_num`) with optional header and row labels."""
    head = ""
    if header is not None:
        corner = '<th class="name"></th>' if row_labels is not None else ""
        head = "<tr>" + corner + "".join(f"<th>{_e(h)}</th>" for h in header) + "</tr>"
    body = []
    for i, row in enumerate(rows):
        label = f'<td class="name">{_e(row_labels[i])}</td>' if row_labels is not None else ""
        body.append(f"<tr>{label}" + "".join(f"<td>{_num(v)}</td>" for v in row) + "</tr>")
    return f"<table>{head}{''.join(body)}</table>"


def _definition_list(items: Iterable[tuple[str, str]]) -> str:
    """``<dl>`` of (label, already-escaped HTML) pairs."""
    pairs = "".join(f"<dt>{_e(k)}</dt><dd>{v}</dd>" for k, v in items)
    return f'<dl class="grid">{pairs}</dl>'


def _poles(value: Any) -> str:
    """Escaped list of poles given as [[re, im], ...]."""
    out = []
    for pole in value if isinstance(value, list) else []:
        if isinstance(pole, list) and len(pole) == 2 and all(isinstance(v, (int, float)) for v in pole):
            re_, im = float(pole[0]), float(pole[1])
            out.append(f"{re_:.4g}" if im == 0 else f"{re_:.4g} {'+' if im > 0 else '−'} {abs(im):.4g}j")
        else:
            out.append(str(pole))
    return _e(", ".join(out)) if out else "—"


def _data_uri(path: Path) -> str:
    mime = IMAGE_TYPES[path.suffix.lower()]
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def _badge(text: str, kind: str) -> str:
    return f'<span class="badge {kind}">{_e(text)}</span>'


# ---------------------------------------------------------------------- reading the run folder
def _read_metrics(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise DipcontrolError(f"{path.parent} has no metrics.json; give the folder a `dipcontrol run` wrote")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DipcontrolError(f"cannot read {path}: {exc}") from None
    if not isinstance(data, dict):
        raise DipcontrolError(f"{path} must hold a JSON object, got {type(data).__name__}")
    return data


def _read_scenario(path: Path) -> tuple[str, dict[str, Any]] | None:
    if not path.is_file():
        return None
    text = path.read_text(encoding="utf-8")
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DipcontrolError(f"{path} is not valid TOML: {exc}") from None


def _read_trajectory(path: Path) -> np.ndarray | None:
    if not path.is_file():
        return None
    with path.open(encoding="utf-8") as fh:
        header = tuple(c.strip() for c in fh.readline().split(","))
        if header != CSV_COLUMNS:
            raise DipcontrolError(
                f"{path} has header {','.join(header)!r}; expected {','.join(CSV_COLUMNS)!r}"
            )
        try:
            return np.loadtxt(fh, delimiter=",", ndmin=2)
        except ValueError as exc:
            raise DipcontrolError(f"{path} has a malformed row: {exc}") from None


def _find_params(tree: Any) -> dict[str, Any] | None:
    """The first table named ``params`` in a parsed TOML document (searched breadth-first)."""
    queue = [tree]
    while queue:
        node = queue.pop(0)
        if isinstance(node, dict):
            if isinstance(node.get("params"), dict):
                return node["params"]
            queue.extend(v for v in node.values() if isinstance(v, dict))
    return None


def _plots(run_dir: Path) -> list[Path]:
    """One file per plot name (SVG preferred over PNG), known plots first."""
    by_stem: dict[str, Path] = {}
    for suffix in (".png", ".svg"):
        for path in sorted(run_dir.glob(f"*{suffix}")):
            by_stem[path.stem] = path
    known = [s for s in PLOT_ORDER if s in by_stem]
    return [by_stem[s] for s in known + sorted(set(by_stem) - set(known))]


def _installed_version(name: str) -> str:
    if name == "dipcontrol":
        return __version__
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


# ---------------------------------------------------------------------- sections
def _status(metrics: dict[str, Any]) -> str:
    """The status line: how the run ended, whether the requirements are met, and why."""
    status = str(metrics.get("status", "unknown"))
    kind = {"stabilized": "ok", "not_settled": "warn"}.get(status, "bad")
    req = metrics.get("requirements_pass")
    badges = _badge(status, kind)
    if isinstance(req, bool):
        badges += _badge("requirements met" if req else "requirements not met", "ok" if req else "bad")
    event = f" at {_num(metrics['t_event'])} s" if metrics.get("t_event") is not None else ""
    return f'<p class="status">{badges}{_num(metrics.get("message"))}{event}</p>'


def _headline(metrics: dict[str, Any]) -> str:
    """Force, costs and the per-signal table: the numbers a reader looks for first."""
    items = []
    for key, label, unit in (("max_abs_u", "max |u|", " N"), ("quadratic", "quadratic cost", "")):
        if key in metrics:
            items.append((label, _num(metrics[key]) + unit))
    j = _dict(metrics.get("j_optim"))
    if j:
        items.append(("J (paper eq. 30)", ", ".join(f"{_e(k)} = {_num(v)}" for k, v in j.items())))
    if metrics.get("engine"):
        items.append(("simulated by", _e(metrics["engine"])))
    return (_definition_list(items) if items else "") + _performance(metrics)


def _reproduce(metrics: dict[str, Any]) -> str:
    command = metrics.get("command")
    if not command:
        return '<p class="sub">No command recorded in metrics.json.</p>'
    return f"<pre><code>{_e(command)}</code></pre>"


def _the_run(run_dir: Path, plots: list[Path]) -> str:
    """The animation and the states plot side by side (the first screen of the report)."""
    gif = run_dir / "animation.gif"
    parts = []
    if gif.is_file():
        parts.append(
            f'<figure><img src="{_data_uri(gif)}" alt="animation of the run">'
            "<figcaption>animation.gif</figcaption></figure>"
        )
    states = [p for p in plots if p.stem == "states"]
    parts += [
        f'<figure><img src="{_data_uri(p)}" alt="states plot"><figcaption>{_e(p.name)}</figcaption></figure>'
        for p in states
    ]
    if not parts:
        return '<p class="sub">No animation.gif and no states plot in the run folder.</p>'
    return f'<div class="hero">{"".join(parts)}</div>'


def _scenario(scenario: tuple[str, dict[str, Any]] | None) -> str:
    if scenario is None:
        return '<p class="sub">No scenario.toml in the run folder.</p>'
    text, tree = scenario
    params = _find_params(tree)
    out = ""
    if params:
        out += "<h3>Physical parameters</h3>" + _table(
            [[v] for v in params.values()], header=["value (SI)"], row_labels=list(params)
        )
    design = tree.get("design_params")
    if isinstance(design, dict):
        out += "<h3>Design model parameters (the controller's model)</h3>" + _table(
            [[v] for v in design.values()], header=["value (SI)"], row_labels=list(design)
        )
    rig = tree.get("rig")
    limits = {k: tree[k] for k in ("u_max", "x_max") if k in tree}
    if isinstance(rig, dict) or limits:
        effects = {**limits, **(rig if isinstance(rig, dict) else {})}
        out += "<h3>Limits and rig effects</h3>" + _table(
            [[v] for v in effects.values()], header=["value (SI)"], row_labels=list(effects)
        )
    return out + f"<h3>Resolved scenario (scenario.toml)</h3><pre><code>{_e(text)}</code></pre>"


def _controller(metrics: dict[str, Any]) -> str:
    ctrl = _dict(metrics.get("controller"))
    items = [(k, _e(ctrl[k])) for k in ("type", "name", "sample_time") if ctrl.get(k) is not None]
    name = str(ctrl.get("name", ""))
    if name.startswith(FRONT_POINT_PREFIX):
        items.append(
            (
                "Pareto front",
                _e(
                    "a point of a Pareto front written by `dipcontrol tune --method nsga2` "
                    f"({name[len('pareto ') :]}); the row of that number in the front's pareto.csv "
                    "gives the values the search predicted (batch RK4, 1 ms; settling by the band "
                    "definition)"
                ),
            )
        )
    out = _definition_list(items) if items else ""
    if _rows(ctrl.get("K")):
        out += "<h3>Gain K (u = −K (x − x_ref))</h3>" + _table(_rows(ctrl["K"]), STATE_LABELS)
    if _rows(ctrl.get("Q")):
        rows = _rows(ctrl["Q"])
        labels = STATE_LABELS if len(rows) == len(STATE_LABELS) else None
        out += "<h3>Q</h3>" + _table(rows, labels, labels)
    if _rows(ctrl.get("R")):
        out += "<h3>R</h3>" + _table(_rows(ctrl["R"]))
    out += f"<h3>Closed-loop poles</h3><p>{_poles(metrics.get('closed_loop_poles'))}</p>"
    solve = _dict(metrics.get("solve_time"))
    if solve:  # an optimising controller: its per-step solve times against its period
        out += "<h3>Solve time per step (ms)</h3>" + _table(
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
    lin = _dict(metrics.get("linear_model"))
    if not lin:
        return '<p class="sub">No linear model in metrics.json.</p>'
    out = ""
    for key in ("A", "B"):
        rows = _rows(lin.get(key))
        if rows:
            labels = STATE_LABELS if len(rows) == len(STATE_LABELS) else None
            header = STATE_LABELS if key == "A" and labels else None
            out += f"<h3>{key}</h3>" + _table(rows, header, labels)
    return out + f"<h3>Open-loop poles</h3><p>{_poles(lin.get('poles'))}</p>"


def _requirements(req: dict[str, Any]) -> str:
    items = []
    for label, ok in req.items():
        kind, word = ("ok", "pass") if ok is True else ("bad", "fail") if ok is False else ("warn", "n/a")
        items.append(f"<li>{_badge(word, kind)}{_e(label)}</li>")
    return f'<ul class="req">{"".join(items)}</ul>' if items else "—"


def _performance(metrics: dict[str, Any]) -> str:
    signals = _dict(metrics.get("signals"))
    if not signals:
        return '<p class="sub">No signal metrics in metrics.json.</p>'
    names = [s for s in SIGNAL_UNITS if s in signals] + sorted(set(signals) - set(SIGNAL_UNITS))
    header = "".join(f"<th>{_e(h)}</th>" for _, h in METRIC_COLUMNS)
    rows = []
    for name in names:
        sig = _dict(signals[name])
        unit = SIGNAL_UNITS.get(name, "")
        paper = _dict(sig.get("paper"))
        span = ' rowspan="2"' if paper else ""
        cells = "".join(f"<td>{_num(sig.get(k))}</td>" for k, _ in METRIC_COLUMNS)
        rows.append(
            f'<tr><td class="name"{span}>{_e(name)} ({_e(unit)})</td>'
            f'<td class="name">this run</td>{cells}'
            f"<td{span}>{_requirements(_dict(sig.get('requirements')))}</td></tr>"
        )
        if paper:
            cells = "".join(f"<td>{_num(paper.get(k))}</td>" for k, _ in METRIC_COLUMNS)
            rows.append(f'<tr class="paper"><td class="name">paper</td>{cells}</tr>')
    return (
        f'<table><tr><th class="name">signal</th><th class="name">source</th>{header}'
        f'<th class="name">requirements (paper\'s Table II)</th></tr>{"".join(rows)}</table>'
        '<p class="sub">Peak and steady-state error in the signal unit; "paper" rows are the '
        "published values for this design where known (the paper's settling times are "
        "stepinfo's); — means undefined (e.g. not settled). Settling time, "
        f"{_e(SETTLING_DEFINITIONS['stepinfo'])} (the states plot marks this one); "
        f"{_e(SETTLING_DEFINITIONS['band'])}.</p>"
    )


def _figures(plots: list[Path]) -> str:
    if not plots:
        return '<p class="sub">No plots in the run folder.</p>'
    return "".join(
        f'<figure><img src="{_data_uri(p)}" alt="{_e(p.stem)} plot">'
        f"<figcaption>{_e(p.name)}</figcaption></figure>"
        for p in plots
    )


def _trajectory(path: Path) -> str:
    table = _read_trajectory(path)
    if table is None:
        return '<p class="sub">No trajectory.csv in the run folder.</p>'
    if table.shape[0] == 0:
        return '<p class="sub">trajectory.csv has no samples.</p>'
    peak = np.max(np.where(np.isfinite(table), np.abs(table), -np.inf), axis=0)
    peak[np.isneginf(peak)] = np.nan
    uri = "data:text/csv;base64," + base64.b64encode(path.read_bytes()).decode("ascii")
    return (
        f"<p>{table.shape[0]} samples over {_num(float(table[-1, 0] - table[0, 0]))} s "
        "(SI units, angles in rad). "
        f'<a class="download" download="trajectory.csv" href="{uri}">Download the CSV</a></p>'
        + _table(
            [[float(v) for v in row] for row in (table[0], table[-1], peak)],
            CSV_COLUMNS,
            ["first sample", "last sample", "max |value|"],
        )
    )


def _versions(metrics: dict[str, Any]) -> str:
    run = {str(k): v for k, v in _dict(metrics.get("versions")).items()}
    names = ["dipcontrol", *DEPENDENCIES]
    names += sorted(set(run) - set(names))
    rows = [[run.get(n, "—"), _installed_version(n)] for n in names]
    return _table(rows, ["run", "this report"], names)


# ---------------------------------------------------------------------- public API
def render_report(run_dir: str | Path) -> str:
    """The report of a run folder as one HTML document (see the module docstring)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise DipcontrolError(f"run folder {run_dir} does not exist or is not a folder")
    metrics = _read_metrics(run_dir / "metrics.json")
    scenario = _read_scenario(run_dir / "scenario.toml")
    name = metrics.get("scenario") or run_dir.name
    ctrl = _dict(metrics.get("controller")).get("name", "?")
    subtitle = f"dipcontrol run report · {metrics.get('plant', '?')} plant, controller {ctrl}"
    plots = _plots(run_dir)
    details = [
        ("Other plots", _figures([p for p in plots if p.stem != "states"])),
        ("Scenario and parameters", _scenario(scenario)),
        ("Controller", _controller(metrics)),
        ("Linear model (A, B)", _linear_model(metrics)),
        ("Trajectory", _trajectory(run_dir / "trajectory.csv")),
        ("Reproduce this run", _reproduce(metrics)),
        ("Versions", _versions(metrics)),
    ]
    # what a reader wants first: the status, the run itself, the headline numbers; then the rest
    body = (
        f"{_status(metrics)}"
        f"<section><h2>The run</h2>{_the_run(run_dir, plots)}</section>"
        f"<section><h2>Headline metrics</h2>{_headline(metrics)}</section>"
        "<section><h2>Details</h2>"
        + "".join(f"<details><summary>{_e(title)}</summary>{html_}</details>" for title, html_ in details)
        + "</section>"
    )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta http-equiv="Content-Security-Policy" content="{_CSP}">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{_e(name)} — dipcontrol report</title><style>{CSS}</style></head><body>"
        f'<h1>{_e(name)}</h1><p class="sub">{_e(subtitle)}</p>'
        f"{body}</body></html>\n"
    )


def build_report(run_dir: str | Path) -> Path:
    """Write ``run_dir/report.html`` from the run folder's files (no simulation); returns its path.

    Parameters
    ----------
    run_dir : folder holding at least ``metrics.json``; ``scenario.toml``, ``trajectory.csv``,
        ``*.png`` / ``*.svg`` plots and ``animation.gif`` are included when present
    """
    path = Path(run_dir) / "report.html"
    text = render_report(run_dir)
    path.write_text(text, encoding="utf-8")
    return path
