"""The one fixed step: a classical Runge-Kutta step, shared by every fixed-step loop.

The sampled closed loop, the Gymnasium environment and the extended Kalman filter's
prediction all step with :func:`rk4_step`; the compiled batch kernel is cross-checked
against the sampled loop.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def rk4_step(f: Callable[[float, np.ndarray], np.ndarray], t: float, z: np.ndarray, h: float) -> np.ndarray:
    """One classical Runge-Kutta step of ``dz/dt = f(t, z)`` from ``(t, z)`` over ``h`` (s)."""
    k1 = f(t, z)
    k2 = f(t + h / 2, z + h / 2 * k1)
    k3 = f(t + h / 2, z + h / 2 * k2)
    k4 = f(t + h, z + h * k3)
    return z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
