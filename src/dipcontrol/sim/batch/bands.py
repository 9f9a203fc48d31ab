"""The band-exit update of ``last_outside`` over one step, shared by both batch kernels."""

from __future__ import annotations

import numba


@numba.njit(inline="always")
def updated_last_outside(
    last: float, e_old: float, e_new: float, band: float, t_old: float, h: float, t_new: float
) -> float:
    """Last time ``|e| > band`` (s) after a step of length h from (t_old, e_old) to (t_new, e_new).

    ``last`` is the value before the step; a band entry within the step is interpolated
    linearly (the band is closed, as in :mod:`dipcontrol.analysis.metrics`).
    """
    out_new = abs(e_new) - band
    if out_new > 0.0:
        return t_new
    out_old = abs(e_old) - band
    if out_old > 0.0:
        return t_old + h * out_old / (out_old - out_new)  # band entry, interpolated
    return last
