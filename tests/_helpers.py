"""Independent helpers shared by test files (computed from samples, not by the code under test)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dipcontrol.model.params import Link, Params
from dipcontrol.sim.outcome import ANGLE_TOL as SETTLE_ANGLE_TOL

#: The repository: the folder above ``tests/``.
ROOT = Path(__file__).resolve().parents[1]

#: Settling bands of the tuning objectives, written out: cart 2 % of the 0.1 m step, angles 0.5 deg.
BANDS = np.array([0.02 * 0.1, SETTLE_ANGLE_TOL, SETTLE_ANGLE_TOL])


def settling_from_samples(t, x, x_ref, t_end, bands=BANDS) -> np.ndarray:
    """Last time each of |x - x_ref| (cart, theta1, theta2) is outside its band, from samples (3,)."""
    keep = t <= t_end + 1e-12
    t, e = t[keep], np.abs(x[keep] - x_ref)[:, [0, 2, 4]]
    times = []
    for i, band in enumerate(bands):
        out = np.flatnonzero(e[:, i] > band)
        if out.size == 0:
            times.append(0.0)
        elif out[-1] == len(t) - 1:
            times.append(t[-1])
        else:
            k = out[-1]
            times.append(t[k] + (t[k + 1] - t[k]) * (e[k, i] - band) / (e[k, i] - e[k + 1, i]))
    return np.array(times)


def fd_jacobian(plant, x, u, h=1e-6):
    """Central differences of ``plant.dynamics`` at ``(x, u)``: A (n, n) and B (n, 1), any n."""
    n = np.size(x)
    a = np.empty((n, n))
    for j in range(n):
        dx = np.zeros(n)
        dx[j] = h
        a[:, j] = (plant.dynamics(x + dx, u) - plant.dynamics(x - dx, u)) / (2 * h)
    b = (plant.dynamics(x, u + h) - plant.dynamics(x, u - h)) / (2 * h)
    return a, b[:, None]


def random_params(rng: np.random.Generator, n: int, friction: bool = True) -> Params:
    """General links (l, L, J independent), with or without friction."""
    links = tuple(
        Link(
            m=rng.uniform(0.05, 1.0),
            L=rng.uniform(0.2, 1.0),
            l=rng.uniform(0.0, 1.0),
            J=rng.uniform(1e-3, 0.05),
            b=rng.uniform(0.0, 0.1) if friction else 0.0,
        )
        for _ in range(n)
    )
    return Params(M=rng.uniform(0.3, 2.0), g=9.81, b0=rng.uniform(0, 0.5) if friction else 0.0, links=links)


def random_states(rng: np.random.Generator, n: int, k: int) -> np.ndarray:
    scale = np.tile([1.0, 2.0], n + 1) * np.r_[1.0, 1.0, np.tile([np.pi, 5.0], n)]
    return rng.uniform(-1, 1, (k, 2 * n + 2)) * scale


def rel_close(got: np.ndarray, expected: np.ndarray, rtol: float) -> None:
    """Agreement to ``rtol`` of the largest entry (entries near zero are judged on that scale)."""
    scale = max(1.0, np.abs(expected).max())
    np.testing.assert_allclose(got, expected, rtol=rtol, atol=rtol * scale)


def mkdocs_build(config: Path, out: Path, *options: str) -> subprocess.CompletedProcess:
    """``mkdocs build -f config -d out OPTIONS`` in a child process (skips without the docs extra)."""
    pytest.importorskip("mkdocs", reason="the docs extra is not installed (pip install -e '.[docs]')")
    return subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "-f", str(config), "-d", str(out), *options],
        cwd=config.parent,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        capture_output=True,
        text=True,
        timeout=1800,
    )


def batch_keywords(**loose) -> dict:
    """``simulate_batch``'s keywords for a table of cases written with flat names: each of
    ``K, x_ref, u_eq, feedback``, the limits, the costs and the effects (``seeds``: ``seed``) goes
    into its value (``law``, ``limits``, ``costs``, ``effects``), the rest is passed on."""
    from dipcontrol.sim.batch import DEPRECATED_KEYWORDS, AffineLaw, BatchCosts, BatchEffects, BatchLimits

    kinds = {"law": AffineLaw, "limits": BatchLimits, "costs": BatchCosts, "effects": BatchEffects}
    out = {
        name: value
        for name, value in loose.items()
        if not any(name in v for v in DEPRECATED_KEYWORDS.values())
    }
    for value, names in DEPRECATED_KEYWORDS.items():
        fields = {"seed" if n == "seeds" else n: loose[n] for n in names if n in loose}
        if fields or (value == "law" and "law" not in out):
            out[value] = kinds[value](**fields)
    return out
