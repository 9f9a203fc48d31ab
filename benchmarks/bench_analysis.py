"""Region of attraction and Monte Carlo speed: batched Numba RK4 vs a plain solve_ivp loop.

Targets: a 100 x 100 grid (10,000 initial states) for 5 s at 1 ms under 3 s; Monte Carlo of
1,000 perturbed plants under 5 s. The baseline (``dipcontrol.simulate``, DOP853, one state at a
time) is measured on a few states in the same run and scaled.
"""

from __future__ import annotations

import time

import numpy as np

from dipcontrol import DoublePendulumCart, Params
from dipcontrol.analysis.robustness import monte_carlo, region_of_attraction
from dipcontrol.control.presets import controller_preset
from dipcontrol.sim import simulate
from dipcontrol.sim.batch import AffineLaw, BatchLimits, simulate_batch


def main() -> None:
    params = Params()
    plant = DoublePendulumCart(params)
    ctrl = controller_preset("paper-poles", plant.linearize())
    simulate_batch(params, AffineLaw(K=ctrl.K[0]), np.zeros((2, 6)), 0.01)  # compile / load the kernel
    angles = np.deg2rad(np.linspace(-30, 30, 100))
    t1, t2 = np.meshgrid(angles, angles, indexing="ij")
    x0 = np.zeros((10_000, 6))
    x0[:, 2], x0[:, 4] = t1.ravel(), t2.ravel()
    t0 = time.perf_counter()
    simulate_batch(params, AffineLaw(K=ctrl.K[0]), x0, 5.0, dt=1e-3, limits=BatchLimits(u_max=20.0))
    grid = time.perf_counter() - t0
    t0 = time.perf_counter()
    n_base = 10
    for x in x0[:: 10_000 // n_base][:n_base]:
        simulate(plant, ctrl, x, 5.0, u_max=20.0, dt_out=0.5)
    base = (time.perf_counter() - t0) / n_base * 10_000
    print(f"ROA grid 100 x 100, 5 s at 1 ms, |u| <= 20 N: {grid:.2f} s (target < 3 s)")
    print(
        f"plain loop of simulate (DOP853), {n_base} states scaled to 10,000: {base:.0f} s "
        f"-> speed-up x{base / grid:.0f}"
    )
    t0 = time.perf_counter()
    res = region_of_attraction(params, ctrl, grid=101, t_final=5.0, u_max=20.0)
    print(
        f"region_of_attraction 101 x 101 with exact bisection: {time.perf_counter() - t0:.2f} s "
        f"(largest equal tilt {res.max_equal_tilt_deg:.2f} deg)"
    )
    sp = ctrl.with_setpoint([0.1, 0, 0, 0, 0, 0])
    t0 = time.perf_counter()
    mc = monte_carlo(params, sp, samples=1000, spread=0.05)
    print(
        f"Monte Carlo 1,000 plants (+-5 %), 5 s at 1 ms: {time.perf_counter() - t0:.2f} s "
        f"(target < 5 s; {mc.success_rate:.1%} recovered)"
    )


if __name__ == "__main__":
    main()
