"""Pareto dominance on objective tables: non-dominated rows, crowding, thinning, the knee.

Every function takes objective values ``F`` (n, k) that are all minimised (multiply a
maximised objective by -1 first) and is plain NumPy: no optimiser, no plant.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "COVER_RTOL",
    "compare_to_front",
    "covers",
    "crowding_distance",
    "knee_point",
    "non_dominated",
    "thin_front",
]

COVER_RTOL = 1e-6
"""Relative tolerance of "at least as good" between a design and a front point: a preset's
gain (SciPy's CARE) and the search's (the batched CARE) differ in the last digits."""


def non_dominated(F: ArrayLike, against: ArrayLike | None = None) -> NDArray[np.bool_]:
    """Which rows of F (n, k) (all minimised) no other row dominates (<= everywhere, < once).

    With ``against`` (m, k), the rows of it count as the other rows instead. Equal rows do not
    dominate each other, so all of them are kept.
    """
    F = np.asarray(F, dtype=float)
    other = F if against is None else np.asarray(against, dtype=float)
    keep = np.ones(len(F), dtype=bool)
    if len(other) == 0:
        return keep
    chunk = max(1, 2_000_000 // (len(other) * F.shape[1]))  # bounds the (chunk, m, k) temporaries
    for i in range(0, len(F), chunk):
        a = F[i : i + chunk, None, :]
        dominated = (np.all(other[None] <= a, axis=2) & np.any(other[None] < a, axis=2)).any(axis=1)
        keep[i : i + chunk] = ~dominated
    return keep


def crowding_distance(F: ArrayLike) -> NDArray[np.float64]:
    """NSGA-II's crowding distance (n,) of the rows of F (n, k): inf at each objective's extremes.

    Per objective, a row's gap between its two neighbours in sorted order, divided by that
    objective's span (1 if the span is 0); the gaps are summed over the objectives.
    """
    F = np.asarray(F, dtype=float)
    n, k = F.shape
    distance = np.zeros(n)
    for j in range(k):
        order = np.argsort(F[:, j], kind="stable")
        f = F[order, j]
        span = f[-1] - f[0]
        gap = np.full(n, np.inf)
        if n > 2:
            gap[1:-1] = (f[2:] - f[:-2]) / (span if span > 0 else 1.0)
        distance[order] += gap
    return distance


def thin_front(F: ArrayLike, size: int) -> NDArray[np.intp]:
    """Rows of F (n, k) to keep, at most ``size``: the most crowded are removed a few at a time
    (a tenth of the excess per round, the distances recomputed between rounds), extremes kept."""
    F = np.asarray(F, dtype=float)
    rows = np.arange(len(F))
    while len(rows) > size:
        excess = len(rows) - size
        d = crowding_distance(F[rows])
        drop = np.argsort(d, kind="stable")[: max(1, excess // 10)]
        rows = np.delete(rows, drop)
    return rows


def knee_point(F: ArrayLike) -> int:
    """Row of F (n, k) nearest the ideal point (each column's minimum) after scaling every
    column to [0, 1] over the rows (a column with no spread scales to 0)."""
    F = np.asarray(F, dtype=float)
    span = F.max(axis=0) - F.min(axis=0)
    scaled = (F - F.min(axis=0)) / np.where(span > 0, span, 1.0)
    return int(np.argmin(np.sqrt((scaled**2).sum(axis=1))))


def covers(front_F: ArrayLike, F: ArrayLike) -> NDArray[np.bool_]:
    """Rows of ``front_F`` (m, k) at least as good as ``F`` (k,) in every objective (all
    minimised), to ``COVER_RTOL`` relative to ``|F|``."""
    F = np.asarray(F, dtype=float)
    slack = COVER_RTOL * np.maximum(np.abs(F), 1e-300)
    return np.all(np.asarray(front_F, dtype=float) <= F + slack, axis=1)


def compare_to_front(front_F: ArrayLike, F: ArrayLike) -> dict[str, Any]:
    """How a design (F (k,), minimised) stands against the front (m, k): ``covered`` (a point is
    at least as good in every objective), ``on_front`` (a point equals it, to ``COVER_RTOL``)
    and ``dominated_by`` (the first ten point numbers, 1-based, at least as good and better
    somewhere; None if there is none). A design with a non-finite entry is none of these."""
    front_F = np.asarray(front_F, dtype=float)
    F = np.asarray(F, dtype=float)
    if not np.isfinite(F).all():
        return {"covered": False, "on_front": False, "dominated_by": None}
    at_least = covers(front_F, F)
    equal = at_least & covers(-front_F, -F)
    by = np.flatnonzero(at_least & ~equal)
    return {
        "covered": bool(at_least.any()),
        "on_front": bool(equal.any()),
        "dominated_by": [int(i) + 1 for i in by[:10]] if by.size else None,
    }
