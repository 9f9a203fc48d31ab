"""The hardware loop's figures and report page: the timing section and the measured run.

:func:`plot_timing` draws the jitter histogram and the per-step latency and compute times;
:func:`plot_hil_states` the measured and estimated positions and the force; :func:`hil_page`
is the report page of a ``hil`` results folder (``dipcontrol hil``): the status and the event
that ended the run, the timing section (jitter, latency, compute, overruns), the outcome, the
events, the rejected frames, then the inputs folded.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from dipcontrol.viz import sections
from dipcontrol.viz.html import as_dict, definition_list, details, escape, figure, number, status_line, table
from dipcontrol.viz.plots import new_figure

__all__ = ["hil_page", "plot_hil_states", "plot_timing"]


def plot_timing(jitter: np.ndarray, latency: np.ndarray, compute: np.ndarray, period: float) -> Figure:
    """Jitter histogram (ms, log counts) beside the latency and compute time per step (ms).

    ``jitter``, ``latency``, ``compute`` (n,) in s (NaN where not measured: a lock-step run has
    no jitter); ``period`` the loop period (s), drawn as the budget.
    """
    fig = new_figure(9.0, 3.4)
    left, right = fig.subplots(1, 2)
    j = np.asarray(jitter, dtype=float)
    j = j[np.isfinite(j)] * 1e3
    if j.size:
        left.hist(j, bins=60, color="tab:blue", log=True)
        left.axvline(
            np.percentile(j, 99), color="tab:red", ls="--", lw=1, label=f"p99 {np.percentile(j, 99):.3f} ms"
        )
        left.legend(loc="upper right", fontsize=8)
    else:
        left.text(0.5, 0.5, "no jitter: lock-step run", ha="center", va="center", transform=left.transAxes)
    left.set_xlabel("jitter: wake-up minus deadline (ms)")
    left.set_ylabel("steps")
    left.grid(True, alpha=0.3)
    steps = np.arange(np.asarray(latency).size)
    right.plot(
        steps,
        np.asarray(latency, dtype=float) * 1e3,
        ".",
        ms=2,
        color="tab:orange",
        label="read-to-write latency",
    )
    right.plot(steps, np.asarray(compute, dtype=float) * 1e3, ".", ms=2, color="tab:green", label="compute")
    right.axhline(period * 1e3, color="tab:red", ls="--", lw=1, label=f"period {period * 1e3:g} ms")
    right.set_yscale("log")
    right.set_xlabel("step")
    right.set_ylabel("time (ms)")
    right.grid(True, alpha=0.3, which="both")
    right.legend(loc="upper right", fontsize=8)
    return fig


def plot_hil_states(t: np.ndarray, y: np.ndarray, x_hat: np.ndarray, u: np.ndarray) -> Figure:
    """The measured (dots) and estimated (lines) cart position and link angles, and the force sent.

    ``t`` (n,) s, ``y`` (n, N + 1) m / rad, ``x_hat`` (n, 2 N + 2), ``u`` (n,) N (NaN: no command).
    """
    n_signals = y.shape[1]
    fig = new_figure(7.0, 1.5 * (n_signals + 1))
    axes = list(fig.subplots(n_signals + 1, 1, sharex=True))
    labels = [("x", "m")] + [(f"θ{i}", "rad") for i in range(1, n_signals)]
    for i, (ax, (name, unit)) in enumerate(zip(axes, labels, strict=False)):
        ax.plot(t, y[:, i], ".", ms=1.5, color="0.5", label="measured")
        ax.plot(t, x_hat[:, 2 * i], color="tab:blue", lw=1, label="estimated")
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].plot(t, u, color="tab:red", lw=1)
    axes[-1].set_ylabel("u (N)")
    axes[-1].set_xlabel("loop time t (s)")
    axes[-1].grid(True, alpha=0.3)
    return fig


def _ms(value: Any) -> str:
    """A time in ms with three decimals (one format down the whole timing table); — if none."""
    return (
        f"{value:.3f}" if isinstance(value, (int, float)) and not isinstance(value, bool) else number(value)
    )


def _timing(doc: dict[str, Any]) -> str:
    timing = as_dict(doc.get("timing"))
    rows = []
    for key, label in (("jitter", "jitter"), ("latency", "read-to-write latency"), ("compute", "compute")):
        s = as_dict(timing.get(key))
        rows.append([label, *(_ms(s.get(k)) for k in ("p50_ms", "p99_ms", "max_ms"))])
    loop = as_dict(doc.get("loop"))
    head = definition_list(
        [
            ("rate", number(loop.get("rate")) + " Hz"),
            ("steps", number(timing.get("steps"))),
            (
                "overruns",
                f"{number(timing.get('overruns'))} "
                f"({number(timing.get('overruns_per_1000'))} per 1000 steps)",
            ),
            ("skipped deadlines", number(timing.get("skipped"))),
            ("clock", "lock-step (simulated; no jitter)" if timing.get("lockstep") else "real time"),
        ]
    )
    return head + table(rows, ["", "p50 (ms)", "p99 (ms)", "max (ms)"])


def hil_page(folder: Path, doc: dict[str, Any]) -> tuple[str, str]:
    """Subtitle and body of a ``hil`` folder's report (see the module docstring)."""
    device = as_dict(doc.get("device"))
    ctrl = as_dict(doc.get("controller"))
    subtitle = (
        f"dipcontrol hardware loop · device {device.get('url', '?')}, controller {ctrl.get('name', '?')}"
    )
    event = f" at {number(doc['t_event'])} s" if doc.get("t_event") is not None else ""
    out = as_dict(doc.get("outcome"))
    outcome = definition_list(
        [
            ("control outcome", escape(out.get("status"))),
            ("entered the goal's bands at", number(out.get("t_caught")) + " s"),
            ("max |u|", number(out.get("max_abs_u")) + " N"),
            ("max |x|", number(out.get("max_abs_x")) + " m"),
            ("running time", number(out.get("duration")) + " s"),
        ]
    )
    events = [
        [e.get("t"), e.get("step"), e.get("from"), e.get("to"), e.get("cause")]
        for e in (doc.get("events") or [])
        if isinstance(e, dict)
    ]
    rejected = as_dict(doc.get("rejected"))
    figures = "".join(
        figure(folder / f"{stem}.png", f"{stem} plot")
        for stem in ("timing", "states")
        if (folder / f"{stem}.png").is_file()
    )
    body = (
        status_line(doc.get("status"), doc.get("message"), "", event)
        + f"<section><h2>Timing</h2>{_timing(doc)}</section>"
        + f"<section><h2>The run</h2>{outcome}{figures}</section>"
        + "<section><h2>Events</h2>"
        + table(events, ["t (s)", "step", "from", "to", "cause"])
        + "<h3>Rejected frames</h3>"
        + (table([[k, v] for k, v in rejected.items()], ["reason", "count"]) if rejected else "<p>none</p>")
        + "</section>"
    )
    body += details(
        [
            (
                "Scenario (scenario.toml)",
                sections.toml_text(sections.read_toml(folder / "scenario.toml"), "scenario.toml"),
            ),
            ("Reproduce this run", sections.reproduce(doc)),
            ("Versions", sections.versions(doc)),
        ]
    )
    return subtitle, body
