"""Independent helpers shared by test files (computed from samples, not by the code under test)."""

from __future__ import annotations

import numpy as np

from dipcontrol.sim.outcome import ANGLE_TOL as SETTLE_ANGLE_TOL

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
