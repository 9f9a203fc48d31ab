"""Model speed: import time, vectorised dynamics on 100,000 states vs a plain per-row loop.

Targets (issue: foundation): ``import dipcontrol`` < 0.5 s; ``dynamics`` on N = 100,000 < 30 ms;
the first call needs no symbolic work (SymPy is not imported).
"""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np


def best_of(fn, repeat: int = 5) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    code = (
        "import time; t = time.perf_counter(); import dipcontrol; "
        "print(time.perf_counter() - t); import sys; print('sympy' in sys.modules)"
    )
    runs = [
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout.split()
        for _ in range(3)
    ]
    print(
        f"import dipcontrol: {min(float(r[0]) for r in runs) * 1e3:.0f} ms "
        f"(target < 500 ms; sympy imported: {runs[0][1]})"
    )

    from dipcontrol import DoublePendulumCart

    plant = DoublePendulumCart()
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (100_000, 6))
    u = rng.uniform(-10, 10, 100_000)
    t0 = time.perf_counter()
    plant.dynamics(x[:10], u[:10])
    print(f"first dynamics call: {(time.perf_counter() - t0) * 1e3:.1f} ms")
    fast = best_of(lambda: plant.dynamics(x, u))
    n_loop = 2000
    loop = best_of(lambda: [plant.dynamics(x[i], u[i]) for i in range(n_loop)], repeat=3)
    loop_full = loop * len(x) / n_loop
    print(f"dynamics, N = 100,000 states: {fast * 1e3:.1f} ms (target < 30 ms)")
    print(
        f"plain per-row loop (measured on {n_loop} rows, scaled): {loop_full * 1e3:.0f} ms "
        f"-> speed-up x{loop_full / fast:.0f}"
    )
    solve = best_of(lambda: np.linalg.solve(plant.mass_matrix(x[:, [0, 2, 4]]), x[:, [1, 3, 5], None]))
    print(
        f"batched numpy.linalg.solve of the 3x3 systems alone: {solve * 1e3:.1f} ms "
        f"(the closed-form adjugate in dynamics avoids it)"
    )


if __name__ == "__main__":
    main()
