"""HTML pieces of the reports: escaping, numbers, tables, figures and the page frame.

Every piece of text from a results folder goes through :func:`escape`; images are ``data:``
URIs; the page has an inline ``<style>``, no script and a Content-Security-Policy that refuses
any other load.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "CSP",
    "CSS",
    "IMAGE_TYPES",
    "STATE_LABELS",
    "STATUS_STYLES",
    "as_dict",
    "badge",
    "data_uri",
    "definition_list",
    "details",
    "escape",
    "figure",
    "matrix_rows",
    "number",
    "page",
    "poles_text",
    "state_labels",
    "status_line",
    "table",
]

STATE_LABELS = ("x", "ẋ", "θ1", "θ̇1", "θ2", "θ̇2")
"""Display labels of the double's six states (:func:`state_labels` for N links)."""


def state_labels(n_states: int = 6) -> tuple[str, ...]:
    """Display labels of 2 N + 2 states: ``x, ẋ, θ1, θ̇1, ..., θN, θ̇N``."""
    return ("x", "ẋ", *(f"{a}{i}" for i in range(1, (n_states - 2) // 2 + 1) for a in ("θ", "θ̇")))


IMAGE_TYPES = {".png": "image/png", ".svg": "image/svg+xml", ".gif": "image/gif"}
"""MIME type of each image suffix a report embeds."""
STATUS_STYLES = {
    "stabilized": "ok",
    "stopped": "ok",  # a hardware run's normal end (its duration, a signal)
    "completed": "ok",
    "found": "ok",
    "recovered": "ok",
    "not_settled": "warn",
    "partly_recovered": "warn",
}
"""Badge style of a status word (any other word is "bad")."""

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
"""The reports' style sheet."""

CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"
"""The reports' content security policy: no network, inline styles and data images only."""


def escape(value: Any) -> str:
    """HTML-escaped text of any value (quotes included, safe in attributes too)."""
    return html.escape(str(value), quote=True)


def number(value: Any, digits: int = 4) -> str:
    """Escaped display of a number (``digits`` significant), a bool or anything else; — for None."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{digits}g}" if math.isfinite(value) else escape(value)
    return escape(value)


def as_dict(value: Any) -> dict:
    """``value`` if it is a dict, else an empty one (JSON read from a file may be anything)."""
    return value if isinstance(value, dict) else {}


def matrix_rows(value: Any) -> list[list[Any]]:
    """A JSON matrix as a list of rows (a flat list is one row); [] when it is not one."""
    if not isinstance(value, list) or not value:
        return []
    if not isinstance(value[0], list):
        return [value]
    return [r if isinstance(r, list) else [r] for r in value]


def table(
    rows: Iterable[Sequence[Any]],
    header: Sequence[str] | None = None,
    row_labels: Sequence[str] | None = None,
) -> str:
    """``<table>`` of numbers (formatted by :func:`number`) with optional header and row labels."""
    head = ""
    if header is not None:
        corner = '<th class="name"></th>' if row_labels is not None else ""
        head = "<tr>" + corner + "".join(f"<th>{escape(h)}</th>" for h in header) + "</tr>"
    body = []
    for i, row in enumerate(rows):
        label = f'<td class="name">{escape(row_labels[i])}</td>' if row_labels is not None else ""
        body.append(f"<tr>{label}" + "".join(f"<td>{number(v)}</td>" for v in row) + "</tr>")
    return f"<table>{head}{''.join(body)}</table>"


def definition_list(items: Iterable[tuple[str, str]]) -> str:
    """``<dl>`` of (label, already-escaped HTML) pairs."""
    pairs = "".join(f"<dt>{escape(k)}</dt><dd>{v}</dd>" for k, v in items)
    return f'<dl class="grid">{pairs}</dl>'


def poles_text(value: Any) -> str:
    """Escaped list of poles given as [[re, im], ...]."""
    out = []
    for pole in value if isinstance(value, list) else []:
        if isinstance(pole, list) and len(pole) == 2 and all(isinstance(v, (int, float)) for v in pole):
            re_, im = float(pole[0]), float(pole[1])
            out.append(f"{re_:.4g}" if im == 0 else f"{re_:.4g} {'+' if im > 0 else '−'} {abs(im):.4g}j")
        else:
            out.append(str(pole))
    return escape(", ".join(out)) if out else "—"


def data_uri(path: Path) -> str:
    """The image file as a base64 ``data:`` URI."""
    mime = IMAGE_TYPES[path.suffix.lower()]
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def badge(text: str, kind: str) -> str:
    """A coloured label; ``kind`` is ok, warn or bad."""
    return f'<span class="badge {kind}">{escape(text)}</span>'


def figure(path: Path, alt: str) -> str:
    """``<figure>`` of an image file (inline) with its file name as caption."""
    caption = f"<figcaption>{escape(path.name)}</figcaption>"
    return f'<figure><img src="{data_uri(path)}" alt="{escape(alt)}">{caption}</figure>'


def details(sections: Iterable[tuple[str, str]]) -> str:
    """The folded ``<details>`` of (title, already-escaped HTML) pairs, under one heading."""
    folded = "".join(f"<details><summary>{escape(t)}</summary>{body}</details>" for t, body in sections)
    return f"<section><h2>Details</h2>{folded}</section>"


def status_line(status: Any, message: Any, extra: str = "", after: str = "") -> str:
    """The status line: the status word as a badge, ``extra`` badges (HTML), the message and
    ``after`` (escaped text)."""
    word = str(status if status is not None else "unknown")
    style = STATUS_STYLES.get(word, "bad")
    return f'<p class="status">{badge(word, style)}{extra}{number(message)}{after}</p>'


def page(title: str, subtitle: str, body: str) -> str:
    """The whole HTML document: head (CSP, style), ``<h1>`` title, subtitle and ``body``."""
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta http-equiv="Content-Security-Policy" content="{CSP}">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{escape(title)} — dipcontrol report</title><style>{CSS}</style></head><body>"
        f'<h1>{escape(title)}</h1><p class="sub">{escape(subtitle)}</p>'
        f"{body}</body></html>\n"
    )
