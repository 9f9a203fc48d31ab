"""A classical Runge-Kutta step, shared by the NumPy fixed-step loops: :func:`rk4_step`.

The sampled closed loop (:mod:`dipcontrol.sim.sampled`), the Gymnasium environment and the
extended Kalman filter's prediction step with :func:`rk4_step`. It is not the only fixed step
in dipcontrol: the compiled batch kernel (:mod:`dipcontrol.sim.batch`) has its own RK4, which
``tests/sim/test_batch.py`` cross-checks against a NumPy RK4 and against the sampled loop; the
NMPC's prediction model (:func:`dipcontrol.control.nmpc_solvers.rk4`, CasADi) and the TVLQR's
Riccati integration have theirs, and the MuJoCo engine steps with MuJoCo's RK4.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def rk4_step(f: Callable[[float, np.ndarray], np.ndarray], t: float, z: np.ndarray, h: float) -> np.ndarray:
    """One classical Runge-Kutta step of ``dz/dt = f(t, z)`` from ``(t, z)`` over ``h``.

    Parameters
    ----------
    f : callable
        The right-hand side ``f(t, z) -> dz/dt``, an array of the shape of ``z``.
    t : float
        Start time (s).
    z : ndarray
        Start state.
    h : float
        Step (s).

    Returns
    -------
    ndarray
        The state at ``t + h``.
    """
    k1 = f(t, z)
    k2 = f(t + h / 2, z + h / 2 * k1)
    k3 = f(t + h / 2, z + h / 2 * k2)
    k4 = f(t + h, z + h * k3)
    return z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
