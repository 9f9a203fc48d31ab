"""Batch kernel speed: one PSO generation (100 rows x 10 s at 1 ms) against a plain baseline.

Run: ``python benchmarks/bench_batch.py [--pso]`` (under a minute on 2 cores; ``--pso`` about
one more). Everything printed is measured in this run, best of several interleaved repeats:

1. the plain baseline: a NumPy RK4 loop stepping all 100 rows at once as arrays (the
   generated ``mass_matrix``/``forcing`` on (100,) arrays, zero-order hold, the J_optim
   integrals), over 1 s and scaled to 10 s;
2. ``simulate_batch`` on the same rows for 10 s, as the tuning objective calls it
   (``settle_tol = 1e-6``), and the ratio;
3. the same generation on the block kernel (the rig-effects path, which ideal rows took before
   the ideal-loop kernel), and the ratio;
4. if ``/work/shared/bench-reference`` exists, its Numba SIMD kernel and ``simulate_batch`` on
   100 rows that run the whole 10 s (Q = I, R = 1 on each one's plant; the reference
   computes J only), and the ratio;
5. N links side by side: row-steps per second of 100 stabilised rows x 2 s at 1 ms (Q = I,
   R = 1 on each plant, no early stops) for N = 1, 2, 3, 4 on the general path (the block
   kernel on the closed form of the chain), and for the double also its generated fast path
   (ideal loop and block kernel);
6. with ``--pso``: the whole search, ``dipcontrol tune --method pso --plant nonlinear`` (its
   ``seconds``, which include loading Numba and the kernel on the first generation) against
   the reference's ``ref_pso.py`` (``nonlinear``, after its warm-up), interleaved, best of 3.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np

from dipcontrol.control.presets import PAPER_X0, paper_setpoint
from dipcontrol.model import _generated as gen
from dipcontrol.model.params import Link, Params
from dipcontrol.model.plant import DoublePendulumCart, plant_for, solve_symmetric3
from dipcontrol.sim import batch as batch_module
from dipcontrol.sim.batch import AffineLaw, BatchCosts, BatchLimits, simulate_batch
from dipcontrol.sim.closed_loop import PAPER_ERROR_WEIGHT
from dipcontrol.tuning.linear_batch import care_batch
from dipcontrol.tuning.objectives import SETTLE_TOL
from dipcontrol.tuning.search import SearchSpace

REFERENCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "bench-reference")
ROWS, T_FINAL, DT, REPEATS = 100, 10.0, 1e-3, 5
N_LINKS_T_FINAL = 2.0  # s of the N-link rows


def population() -> np.ndarray:
    """LQR gains (100, 6) of random weights in the search space (a first PSO generation)."""
    space = SearchSpace()
    lo, hi = space.bounds()
    Q, R = space.weights(lo + (hi - lo) * np.random.default_rng(1).random((ROWS, 4)))
    lin = DoublePendulumCart(Params()).linearize()
    return care_batch(lin.A, lin.B, Q, R).K[:, 0, :]


def numpy_rk4(K: np.ndarray, t_final: float) -> np.ndarray:
    """All rows at once as NumPy arrays: RK4 with u held, itse and effort as extra states."""
    p, ref = Params().as_tuple(), paper_setpoint()
    x = np.tile(PAPER_X0, (len(K), 1))
    effort, itse = np.zeros(len(K)), np.zeros(len(K))

    def rhs(z, u):
        m = gen.mass_matrix(p, z[:, 2], z[:, 4])
        f = gen.forcing(p, z[:, 0], z[:, 1], z[:, 2], z[:, 3], z[:, 4], z[:, 5], u)
        a = solve_symmetric3(*m, *f)
        return np.stack([z[:, 1], a[0], z[:, 3], a[1], z[:, 5], a[2]], axis=1)

    def ws(z):
        return ((z - ref) ** 2 * PAPER_ERROR_WEIGHT).sum(axis=1)

    for k in range(round(t_final / DT)):  # no stops: rows that fall overflow (ignored)
        t = k * DT
        u = -((x - ref) * K).sum(axis=1)
        k1 = rhs(x, u)
        z2 = x + DT / 2 * k1
        k2 = rhs(z2, u)
        z3 = x + DT / 2 * k2
        k3 = rhs(z3, u)
        z4 = x + DT * k3
        k4 = rhs(z4, u)
        itse += DT / 6 * (t * ws(x) + (2 * t + DT) * (ws(z2) + ws(z3)) + (t + DT) * ws(z4))
        effort += DT * u * u
        x = x + DT / 6 * (k1 + 2 * (k2 + k3) + k4)
    return x


def reference_kernel():
    """The reference's nonlinear J for 100 candidates, or None when it is not installed."""
    if not os.path.isdir(REFERENCE):
        return None
    sys.path.insert(0, REFERENCE)
    try:
        import batched
        import nbkernels
    except ImportError:
        return None
    X = np.tile([1.0, 1.0, 1.0, 1.0], (ROWS, 1))  # Q = I, R = 1: no row stops early
    K_ref = batched.care_eig(X)[0]
    return lambda: nbkernels.nl_cost_rk4_numba_simd(K_ref, X[:, 3], DT, round(T_FINAL / DT))


def block_kernel(run, switch: str = "IDEAL_LOOP", value: bool = False):
    """``run`` with every row on the block kernel (the ideal-loop kernel switched off), or with
    another switch of :mod:`dipcontrol.sim.batch` set (``CHAIN_PHYSICS``: the general path)."""

    def blocked():
        default = getattr(batch_module, switch)
        setattr(batch_module, switch, value)
        try:
            return run()
        finally:
            setattr(batch_module, switch, default)

    return blocked


def chain(n_links: int) -> Params:
    """The plant of N links: the presets cartpole, the double and triple; four 0.3 m rods."""
    if n_links == 4:
        return Params(M=1.0, g=9.81, b0=0.0, links=(Link.uniform_rod(0.1, 0.3),) * 4)
    return {1: Params.preset("cartpole"), 2: Params(), 3: Params.preset("triple")}[n_links]


def n_link_runs() -> dict[str, object]:
    """Runs of 100 stabilised rows x N_LINKS_T_FINAL on each N (timed as row-steps per second)."""
    runs = {}
    for n in (1, 2, 3, 4):
        params = chain(n)
        lin = plant_for(params).linearize()
        K = care_batch(lin.A, lin.B, np.ones((1, 2 * n + 2)), np.ones(1)).K[0, 0]
        x0 = np.zeros((ROWS, 2 * n + 2))
        x0[:, 2::2] = np.deg2rad(np.linspace(0.1, 1.0, ROWS))[:, None]

        def run(params=params, K=K, x0=x0):
            return simulate_batch(params, AffineLaw(K=K), x0, N_LINKS_T_FINAL, dt=DT)

        runs[f"N={n} general"] = block_kernel(run, "CHAIN_PHYSICS", True) if n == 2 else run
        if n == 2:
            runs["N=2 generated, ideal loop"] = run
            runs["N=2 generated, block kernel"] = block_kernel(run)
    return runs


def pso_search(repeats: int = 3) -> None:
    """``dipcontrol tune`` (PSO 100 x 50, nonlinear) against ``ref_pso.py``, interleaved."""
    src = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src")
    env = dict(os.environ, PYTHONPATH=src)
    tune = [
        sys.executable,
        "-m",
        "dipcontrol",
        "tune",
        "--method",
        "pso",
        "--plant",
        "nonlinear",
        "--out",
        "/tmp/bench_batch_tune",
        "--force",
        "--json",
    ]
    ours, ref = np.inf, np.inf
    for _ in range(repeats):
        out = subprocess.run(tune, env=env, capture_output=True, text=True, check=True).stdout
        ours = min(ours, json.loads(out)["seconds"])
        if os.path.isdir(REFERENCE):
            out = subprocess.run(
                [sys.executable, "ref_pso.py"], cwd=REFERENCE, capture_output=True, text=True, check=True
            ).stdout
            ref = min(ref, json.loads(out)["nonlinear"])
    print(f"PSO 100 x 50 on the nonlinear plant (best of {repeats}): dipcontrol tune {ours:.2f} s", end="")
    print(
        f", reference {ref:.2f} s -> tune / reference = {ours / ref:.2f}"
        if np.isfinite(ref)
        else ", reference not found"
    )


def main() -> None:
    K = population()
    costs = BatchCosts(error_weight=PAPER_ERROR_WEIGHT)
    limits = BatchLimits(settle_tol=SETTLE_TOL)

    def batched(gains: np.ndarray):
        law = AffineLaw(K=gains, x_ref=paper_setpoint())
        return simulate_batch(Params(), law, PAPER_X0, T_FINAL, dt=DT, limits=limits, costs=costs)

    reference = reference_kernel()
    lin = DoublePendulumCart(Params()).linearize()
    K_one = np.tile(care_batch(lin.A, lin.B, np.ones((1, 6)), np.ones(1)).K[0, 0], (ROWS, 1))
    runs = {
        "numpy": lambda: numpy_rk4(K, 1.0),
        "batch": lambda: batched(K),
        "block": block_kernel(lambda: batched(K)),
        "batch_full": lambda: batched(K_one),
    }
    if reference is not None:
        runs["reference"] = reference
    links = n_link_runs()
    runs.update(links)
    with np.errstate(all="ignore"):
        for run in runs.values():  # compile / load the kernels
            run()
    best = dict.fromkeys(runs, np.inf)
    for _ in range(REPEATS):
        for name, run in runs.items():
            t0 = time.perf_counter()
            with np.errstate(all="ignore"):
                run()
            best[name] = min(best[name], time.perf_counter() - t0)
    base = best["numpy"] * T_FINAL  # 1 s measured, scaled to 10 s
    batch = best["batch"]
    print(f"one PSO generation, {ROWS} rows x {T_FINAL:g} s at {DT * 1e3:g} ms (best of {REPEATS})")
    print(f"  plain NumPy RK4 over the rows, 1 s scaled to {T_FINAL:g} s: {base:.2f} s")
    print(
        f"  simulate_batch (settle_tol {SETTLE_TOL:g}): {batch * 1e3:.1f} ms -> speed-up x{base / batch:.0f}"
    )
    print(
        f"  the same on the block kernel (rig-effects path): {best['block'] * 1e3:.1f} ms "
        f"-> block / ideal-loop kernel = {best['block'] / batch:.2f}"
    )
    if reference is None:
        print(f"  reference kernel: {REFERENCE} not found, skipped")
    else:
        ref = best["reference"]
        full = best["batch_full"]
        print(
            f"  full-length rows (Q = I, R = 1 x {ROWS}): simulate_batch {full * 1e3:.1f} ms, "
            f"reference SIMD kernel (its plant, J only) {ref * 1e3:.1f} ms "
            f"-> simulate_batch / reference = {full / ref:.2f}"
        )
    print(f"N links: {ROWS} rows x {N_LINKS_T_FINAL:g} s at {DT * 1e3:g} ms, row-steps per second")
    for name, run in links.items():
        res = run()
        steps = np.round(res.t_end / DT).sum()  # the steps taken (a row that fell stops)
        print(
            f"  {name:<28} {steps / best[name] / 1e6:6.2f} M/s  ({best[name] * 1e3:.1f} ms, "
            f"{np.mean(res.status == 0):.0%} of the rows completed)"
        )


if __name__ == "__main__":
    main()
    if "--pso" in sys.argv[1:]:
        pso_search()
