"""Benchmark of the LQR weight search: per-candidate baseline vs batched scoring vs full runs.

Run: ``python benchmarks/bench_tuning.py`` (about a minute on 2 cores). Everything printed is
measured in this run (wall time, best of several repeats where it is cheap):

1. the plain baseline: python-control ``lqr`` + SciPy ``solve_ivp`` per candidate, for 10
   candidates, on the linear (30 s, for the infinite-horizon value) and the nonlinear plant;
2. batched scoring of 100 candidates (``Objective``), and the sampled linear response with
   and without the one-thread BLAS limit that ``Objective`` applies;
3. optimiser bookkeeping alone (an objective that costs nothing): pymoo's PSO and GA vs the
   hand-written PSO, 100 x 50;
4. PSO 100 x 50 end to end on the linear plant (target < 0.5 s) and on the nonlinear plant
   (target < 5 s), pymoo's PSO on the same objective, and GA; plus where each PSO leaves R,
   whose optimum is its lower bound.
"""

from __future__ import annotations

import time

import control
import numpy as np
from scipy.integrate import solve_ivp
from threadpoolctl import threadpool_limits

from dipcontrol.metrics import settling_bands
from dipcontrol.model import DoublePendulumCart
from dipcontrol.params import Params
from dipcontrol.presets import PAPER_ERROR_WEIGHT, PAPER_X0, paper_setpoint
from dipcontrol.tuning.linear_batch import care_batch
from dipcontrol.tuning.objectives import Objective, linear_response
from dipcontrol.tuning.search import SearchSpace, _batch_problem, _ParticleSwarm, tune

POP, GENS, SEED = 100, 50, 0
X_REF = paper_setpoint()


def best_of(fn, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def population(n: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    space = SearchSpace()
    lo, hi = space.bounds()
    return space.weights(lo + (hi - lo) * np.random.default_rng(seed).random((n, 4)))


def baseline(Q: np.ndarray, R: np.ndarray, nonlinear: bool) -> list[float]:
    """J_optim per candidate: control.lqr, then solve_ivp (DOP853) with the integrals."""
    plant = DoublePendulumCart(Params())
    lin = plant.linearize()
    W = PAPER_ERROR_WEIGHT
    values = []
    for q, r in zip(Q, R):
        K, _, _ = control.lqr(lin.A, lin.B, np.diag(q), np.array([[r]]))
        K = np.asarray(K)[0]

        def rhs(t, z, K=K, r=r):
            e = z[:6] - X_REF
            u = -K @ e
            dx = plant.dynamics(z[:6], u) if nonlinear else lin.A @ e + lin.B[:, 0] * u
            return np.concatenate((dx, [0.5 * r * u * u, t * (W * e) @ e]))

        z0 = np.concatenate((PAPER_X0, [0.0, 0.0]))
        sol = solve_ivp(rhs, (0.0, 10.0 if nonlinear else 30.0), z0, method="DOP853",
                        rtol=1e-9, atol=1e-11)
        values.append(float(sol.y[6, -1] + sol.y[7, -1]))
    return values


def bookkeeping() -> dict[str, float]:
    """Seconds of 100 x 50 optimiser work alone (objective: a sum of squares)."""
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.algorithms.soo.nonconvex.pso import PSO

    lo, hi = SearchSpace().bounds()

    def cheap(Y):
        return ((Y - lo) ** 2).sum(axis=1)

    def pymoo_run(algorithm):
        problem = _batch_problem()(lo, hi, cheap)
        algorithm.setup(problem, seed=SEED)
        for _ in range(GENS):
            pop = algorithm.ask()
            algorithm.evaluator.eval(problem, pop)
            algorithm.tell(infills=pop)

    def own():
        swarm = _ParticleSwarm(lo, hi, POP, SEED, cheap)
        for _ in range(GENS):
            swarm.step()

    return {"pymoo PSO": best_of(lambda: pymoo_run(PSO(pop_size=POP)), 3),
            "pymoo GA": best_of(lambda: pymoo_run(GA(pop_size=POP, eliminate_duplicates=True)), 3),
            "own PSO": best_of(own, 3)}


def pymoo_pso_end_to_end() -> tuple[float, float, float]:
    """pymoo's PSO on the same batched linear objective: seconds, best value, best R."""
    from pymoo.algorithms.soo.nonconvex.pso import PSO

    space, obj = SearchSpace(), Objective()

    def score(Y):
        return obj(*space.weights(Y)).value

    t0 = time.perf_counter()
    with threadpool_limits(limits=1, user_api="blas"):
        problem = _batch_problem()(*space.bounds(), score)
        algorithm = PSO(pop_size=POP)
        algorithm.setup(problem, seed=SEED)
        for _ in range(GENS):
            pop = algorithm.ask()
            algorithm.evaluator.eval(problem, pop)
            algorithm.tell(infills=pop)
    seconds = time.perf_counter() - t0
    _, R = space.weights(algorithm.opt[0].X[None])
    return seconds, float(algorithm.opt[0].F[0]), float(R[0])


def main() -> None:
    print(f"dipcontrol tuning benchmark: population {POP}, {GENS} generations, seed {SEED}\n")

    # 1 + 2: scoring candidates
    Q10, R10 = population(10)
    Q, R = population(POP)
    rows = []
    for plant in ("linear", "nonlinear"):
        t0 = time.perf_counter()
        base = np.array(baseline(Q10, R10, nonlinear=plant == "nonlinear"))
        t_base = (time.perf_counter() - t0) / len(R10)
        obj = Objective(plant=plant)
        obj(Q[:2], R[:2])  # load and compile (the Numba kernel on the nonlinear plant)
        rel = np.abs(base - obj(Q10, R10).value) / np.abs(base)
        t_batch = best_of(lambda obj=obj: obj(Q, R), 5 if plant == "linear" else 3) / POP
        rows.append((plant, t_base, t_batch, np.median(rel), rel.max()))
    print("scoring J_optim, per candidate")
    print(f"{'plant':<10}{'baseline':>12}{'batch of 100':>15}{'speed-up':>10}{'evals/s':>10}"
          f"{'rel. diff median / max':>26}")
    for plant, t_base, t_batch, med, worst in rows:
        print(f"{plant:<10}{t_base * 1e3:>9.2f} ms{t_batch * 1e3:>12.3f} ms"
              f"{t_base / t_batch:>9.0f}x{1 / t_batch:>10.0f}{med:>16.1e} / {worst:.1e}")
    print("(linear: exact vs DOP853 over 30 s; nonlinear: 1 ms RK4 with zero-order hold vs "
          "DOP853 with the continuous law)")
    lin = Objective().linear
    K = care_batch(lin.A, lin.B, Q, R).K
    args = (lin.A - lin.B @ K, K, PAPER_X0 - X_REF, settling_bands(PAPER_X0, X_REF), 10.0, 1e-3)
    t_free = best_of(lambda: linear_response(*args))
    with threadpool_limits(limits=1, user_api="blas"):
        t_one = best_of(lambda: linear_response(*args))
    print(f"sampled linear response of 100 candidates (10 s at 1 ms, the settling objective): "
          f"{t_one * 1e3:.1f} ms on 1 BLAS thread, {t_free * 1e3:.1f} ms on the default "
          f"threads\n")

    # 3: bookkeeping alone
    book = bookkeeping()
    print("optimiser bookkeeping alone, 100 x 50 (objective costs nothing)")
    for name, seconds in book.items():
        print(f"  {name:<10} {seconds:.3f} s  ({seconds / GENS * 1e3:.2f} ms per generation)")

    # 4: end to end
    print("\nend to end, 100 x 50 (search time; the final DOP853 check of the winner apart)")
    runs = {}
    for method, plant, repeats in (("pso", "linear", 3), ("ga", "linear", 1),
                                   ("pso", "nonlinear", 2), ("ga", "nonlinear", 1)):
        results, totals = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            results.append(tune(method, population=POP, generations=GENS, seed=SEED, plant=plant))
            totals.append(time.perf_counter() - t0)
        res = min(results, key=lambda r: r.seconds)
        runs[method, plant] = res
        target = {"linear": 0.5, "nonlinear": 5.0}[plant] if method == "pso" else None
        verdict = "" if target is None else \
            f"  target < {target:g} s: {'met' if res.seconds < target else 'MISSED'}"
        print(f"  {method.upper():<4}{plant:<10} search {res.seconds:6.2f} s (best of {repeats}), "
              f"with the check {min(totals):5.2f} s, {res.evaluations / res.seconds:6.0f} evals/s, "
              f"J = {res.value:.8g}, R = {res.R:.6g}, {res.nonlinear_status}{verdict}")
    seconds, value, r_best = pymoo_pso_end_to_end()
    own = runs["pso", "linear"]
    print(f"  pymoo PSO linear  search {seconds:6.2f} s, J = {value:.8g}, "
          f"R / lower bound - 1 = {r_best / 1e-3 - 1:.1e}")
    print(f"  own PSO: {seconds / own.seconds:.1f}x faster end to end than pymoo's PSO; "
          f"R / lower bound - 1 = {own.R / 1e-3 - 1:.1e}")
    print(f"  scoring 50 batches of 100 alone: {POP * GENS * rows[0][2]:.2f} s linear, "
          f"{POP * GENS * rows[1][2]:.2f} s nonlinear (random candidates)")
    print(f"  speed-up of the PSO run over the baseline loop (5000 x its per-candidate time): "
          f"{POP * GENS * rows[0][1] / own.seconds:.0f}x linear, "
          f"{POP * GENS * rows[1][1] / runs['pso', 'nonlinear'].seconds:.0f}x nonlinear")


if __name__ == "__main__":
    main()
