"""Benchmark of the LQR weight search: every figure beside a plain baseline of the same run.

Run: ``python benchmarks/bench_tuning.py`` (30-60 s on 2 cores, the reference included).
Everything printed is measured in this run (wall time, best of several repeats
where it is cheap); ``ratio`` is baseline time / dipcontrol time, so above 1 is faster.

1. scoring J_optim per candidate: the plain loop (python-control ``lqr`` + SciPy ``solve_ivp``
   DOP853 per candidate, 10 candidates; linear over 30 s for the infinite-horizon value) vs the
   batched ``Objective`` on 100 candidates, linear and nonlinear plant;
2. the linear kernels: ``care_batch`` and ``care_batch`` + ``j_optim_terms`` vs a loop of
   ``scipy.linalg.solve_continuous_are`` (+ two ``solve_continuous_lyapunov``), one BLAS thread;
3. the sampled linear response of 100 candidates (the settling objective) on one BLAS thread,
   as ``Objective`` runs it, vs OpenBLAS's default threads;
4. optimiser bookkeeping alone (an objective that costs nothing): the hand-written PSO vs
   pymoo's PSO, and pymoo's GA, 100 x 50;
5. PSO 100 x 50 end to end (search time, the checks of the winner apart): linear plant vs
   pymoo's PSO on the same objective, both plants vs 5000 times the baseline loop; GA;
6. the measuring stick ``../shared/bench-reference`` beside the checkout (or
   ``$DIPCONTROL_BENCH_REFERENCE``;
   skipped if absent): its ``ref_pso.py`` in a subprocess, beside dipcontrol's PSO 100 x 50 on
   both plants and one ``dipcontrol tune --json`` in a subprocess.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import control
import numpy as np
import scipy.linalg as sl
from scipy.integrate import solve_ivp
from threadpoolctl import threadpool_limits

from dipcontrol.control.presets import PAPER_X0, paper_setpoint
from dipcontrol.model.params import Params
from dipcontrol.model.plant import DoublePendulumCart
from dipcontrol.sim.closed_loop import PAPER_ERROR_WEIGHT
from dipcontrol.sim.outcome import settling_bands
from dipcontrol.tuning.linear_batch import care_batch, j_optim_terms
from dipcontrol.tuning.objectives import Objective, linear_response
from dipcontrol.tuning.search import SearchSpace, _ParticleSwarm, population_problem, tune

POP, GENS, SEED = 100, 50, 0
X_REF = paper_setpoint()
REFERENCE = Path(
    os.environ.get(
        "DIPCONTROL_BENCH_REFERENCE", Path(__file__).resolve().parents[2] / "shared" / "bench-reference"
    )
)
WIDTH = 58


def best_of(fn, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def fmt(seconds: float) -> str:
    return f"{seconds * 1e3:9.2f} ms" if seconds < 1 else f"{seconds:9.3f} s "


def row(label: str, seconds: float, baseline: float, baseline_label: str) -> None:
    """One figure: dipcontrol's time, the baseline's, their ratio (baseline / dipcontrol)."""
    print(
        f"  {label:<{WIDTH}}{fmt(seconds)}  {baseline_label:<22}{fmt(baseline)}"
        f"  ratio {baseline / seconds:7.2f}"
    )


def header(title: str) -> None:
    print(f"\n{title}\n  {'':<{WIDTH}}{'dipcontrol':>12}  {'baseline':<22}{'':>12}  (baseline / dipcontrol)")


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
    for q, r in zip(Q, R, strict=True):
        K, _, _ = control.lqr(lin.A, lin.B, np.diag(q), np.array([[r]]))
        K = np.asarray(K)[0]

        def rhs(t, z, K=K, r=r):
            e = z[:6] - X_REF
            u = -K @ e
            dx = plant.dynamics(z[:6], u) if nonlinear else lin.A @ e + lin.B[:, 0] * u
            return np.concatenate((dx, [0.5 * r * u * u, t * (W * e) @ e]))

        z0 = np.concatenate((PAPER_X0, [0.0, 0.0]))
        sol = solve_ivp(rhs, (0.0, 10.0 if nonlinear else 30.0), z0, method="DOP853", rtol=1e-9, atol=1e-11)
        values.append(float(sol.y[6, -1] + sol.y[7, -1]))
    return values


def scipy_care_loop(A, B, Q, R, with_cost: bool) -> None:
    """The plain per-candidate loop: SciPy CARE (and the two Lyapunov solves of J_optim)."""
    E = np.diag(PAPER_ERROR_WEIGHT)
    for q, r in zip(Q, R, strict=True):
        S = sl.solve_continuous_are(A, B, np.diag(q), np.array([[r]]))
        if with_cost:
            K = B.T @ S / r
            Acl = A - B @ K
            X = sl.solve_continuous_lyapunov(Acl.T, -E)
            sl.solve_continuous_lyapunov(Acl.T, -X)
            sl.solve_continuous_lyapunov(Acl.T, -r * K.T @ K)


def bookkeeping() -> dict[str, float]:
    """Seconds of 100 x 50 optimiser work alone (objective: a sum of squares)."""
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.algorithms.soo.nonconvex.pso import PSO

    lo, hi = SearchSpace().bounds()

    def cheap(Y):
        return ((Y - lo) ** 2).sum(axis=1)

    def pymoo_run(algorithm):
        problem = population_problem(lo, hi, 1, cheap)
        algorithm.setup(problem, seed=SEED)
        for _ in range(GENS):
            pop = algorithm.ask()
            algorithm.evaluator.eval(problem, pop)
            algorithm.tell(infills=pop)

    def own():
        swarm = _ParticleSwarm(lo, hi, POP, SEED, cheap)
        for _ in range(GENS):
            swarm.step()

    return {
        "pymoo PSO": best_of(lambda: pymoo_run(PSO(pop_size=POP)), 3),
        "pymoo GA": best_of(lambda: pymoo_run(GA(pop_size=POP, eliminate_duplicates=True)), 3),
        "own PSO": best_of(own, 3),
    }


def pymoo_pso_end_to_end() -> tuple[float, float, float]:
    """pymoo's PSO on the same batched linear objective: seconds, best value, best R."""
    from pymoo.algorithms.soo.nonconvex.pso import PSO

    space, obj = SearchSpace(), Objective()

    def score(Y):
        return obj(*space.weights(Y)).value

    t0 = time.perf_counter()
    with threadpool_limits(limits=1, user_api="blas"):
        problem = population_problem(*space.bounds(), 1, score)
        algorithm = PSO(pop_size=POP)
        algorithm.setup(problem, seed=SEED)
        for _ in range(GENS):
            pop = algorithm.ask()
            algorithm.evaluator.eval(problem, pop)
            algorithm.tell(infills=pop)
    seconds = time.perf_counter() - t0
    _, R = space.weights(algorithm.opt[0].X[None])
    return seconds, float(algorithm.opt[0].F[0]), float(R[0])


def scoring() -> dict[str, tuple[float, float]]:
    """1: per-candidate seconds (baseline loop, batch of POP) per plant."""
    header("1. scoring J_optim, per candidate (baseline: control.lqr + DOP853 per candidate)")
    Q10, R10 = population(10)
    Q, R = population(POP)
    out = {}
    for plant in ("linear", "nonlinear"):
        t0 = time.perf_counter()
        base = np.array(baseline(Q10, R10, nonlinear=plant == "nonlinear"))
        t_base = (time.perf_counter() - t0) / len(R10)
        obj = Objective(plant=plant)
        obj(Q[:2], R[:2])  # load and compile (the Numba kernel on the nonlinear plant)
        rel = np.abs(base - obj(Q10, R10).value) / np.abs(base)
        t_batch = best_of(lambda obj=obj: obj(Q, R), 5 if plant == "linear" else 3) / POP
        row(
            f"{plant}, batch of {POP} (rel. diff. median {np.median(rel):.0e}, max {rel.max():.0e})",
            t_batch,
            t_base,
            "loop",
        )
        out[plant] = (t_base, t_batch)
    print(
        "  (linear: exact vs DOP853 over 30 s; nonlinear: 1 ms RK4 with zero-order hold vs "
        "DOP853 with the continuous law)"
    )
    return out


def kernels() -> None:
    """2 + 3: the linear kernels vs SciPy loops, the sampled response vs default threads."""
    header("2. linear kernels (baseline: a loop of scipy.linalg solvers, one BLAS thread)")
    lin = Objective().linear
    A, B = lin.A, lin.B
    z0, E = PAPER_X0 - X_REF, np.diag(PAPER_ERROR_WEIGHT)
    for n in (100, 1000):
        Q, R = population(n, seed=2)

        def batch(Q=Q, R=R):
            care = care_batch(A, B, Q, R)
            j_optim_terms(A, B, care.K, R, z0, E, poles=care.poles)

        repeats = 10 if n == 100 else 3
        with threadpool_limits(limits=1, user_api="blas"):
            t_care = best_of(lambda Q=Q, R=R: care_batch(A, B, Q, R), repeats)
            t_both = best_of(batch, repeats)
            t_plain = best_of(
                lambda Q=Q, R=R: j_optim_terms(A, B, care_batch(A, B, Q, R).K, R, z0, E), repeats
            )
            loop = best_of(lambda Q=Q, R=R: scipy_care_loop(A, B, Q, R, False), 1)
            loop_cost = best_of(lambda Q=Q, R=R: scipy_care_loop(A, B, Q, R, True), 1)
        row(f"care_batch, batch {n}", t_care, loop, "solve_continuous_are")
        row(f"care_batch + j_optim_terms, batch {n}", t_both, loop_cost, "CARE + 3 Lyapunov")
        row("  the same vs j_optim_terms computing the poles again", t_both, t_plain, "poles again")

    header("3. sampled linear response, 100 candidates, 10 s at 1 ms (baseline: BLAS threads)")
    Q, R = population(POP)
    K = care_batch(A, B, Q, R).K
    args = (A - B @ K, K, z0, settling_bands(PAPER_X0, X_REF), 10.0, 1e-3)
    t_free = best_of(lambda: linear_response(*args))
    with threadpool_limits(limits=1, user_api="blas"):
        t_one = best_of(lambda: linear_response(*args))
    row("one BLAS thread (as Objective runs it)", t_one, t_free, "default threads")


def end_to_end(scored: dict[str, tuple[float, float]]) -> dict[tuple[str, str], float]:
    """4 + 5: bookkeeping, then the searches. Returns best search seconds per (method, plant)."""
    header("4. optimiser bookkeeping alone, 100 x 50 (objective costs nothing)")
    book = bookkeeping()
    row("hand-written PSO", book["own PSO"], book["pymoo PSO"], "pymoo PSO")
    row("pymoo GA (kept: the standard operators)", book["pymoo GA"], book["pymoo PSO"], "pymoo PSO")

    header("5. end to end, 100 x 50, search time (baseline: 5000 x the loop's candidate)")
    best: dict[tuple[str, str], float] = {}
    for method, plant, repeats in (
        ("pso", "linear", 3),
        ("ga", "linear", 1),
        ("pso", "nonlinear", 2),
        ("ga", "nonlinear", 1),
    ):
        results = [
            tune(method, population=POP, generations=GENS, seed=SEED, plant=plant) for _ in range(repeats)
        ]
        res = min(results, key=lambda r: r.seconds)
        best[method, plant] = res.seconds
        row(
            f"{method.upper()} {plant} (best of {repeats}; checks {res.check_seconds:.2f} s)",
            res.seconds,
            POP * GENS * scored[plant][0],
            "5000 x loop",
        )
        print(
            f"  {'':<4}J = {res.value:.10g}, R = {res.R:.6g}, {res.evaluations} evaluations, "
            f"nonlinear check {res.nonlinear_status}"
        )
    seconds, value, r_best = pymoo_pso_end_to_end()
    row("PSO linear vs pymoo's PSO on the same objective", best["pso", "linear"], seconds, "pymoo PSO")
    print(f"  {'':<4}pymoo: J = {value:.10g}, R / lower bound - 1 = {r_best / 1e-3 - 1:.1e}")
    print(
        f"  scoring 50 batches of {POP} random candidates alone (section 1): "
        f"{POP * GENS * scored['linear'][1]:.2f} s linear, "
        f"{POP * GENS * scored['nonlinear'][1]:.2f} s nonlinear"
    )
    return best


def reference(best: dict[tuple[str, str], float]) -> None:
    """6: the reference PSO in a subprocess, beside ours and one `dipcontrol tune` run."""
    script = REFERENCE / "ref_pso.py"
    print(f"\n6. the reference PSO 100 x 50 ({script})")
    if not script.is_file():
        print("  not found: skipped (set DIPCONTROL_BENCH_REFERENCE to its folder)")
        return
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, cwd=REFERENCE, timeout=600
    )
    if proc.returncode:
        print(f"  ref_pso.py failed ({proc.returncode}): {proc.stderr.strip()[-300:]}")
        return
    ref = json.loads(proc.stdout.strip().splitlines()[-1])
    print(f"  ref_pso.py ran {time.perf_counter() - t0:.1f} s (its own best of 2 after a warm-up)")
    with tempfile.TemporaryDirectory() as tmp:
        cli = subprocess.run(
            [
                sys.executable,
                "-m",
                "dipcontrol",
                "tune",
                "--method",
                "pso",
                "--population",
                str(POP),
                "--generations",
                str(GENS),
                "--seed",
                str(SEED),
                "--json",
                "--out",
                str(Path(tmp) / "tune"),
            ],
            capture_output=True,
            text=True,
            timeout=600,
        )
    cli_seconds = json.loads(cli.stdout)["seconds"] if cli.returncode == 0 else float("nan")
    header("  dipcontrol vs the reference (baseline: the reference's time)")
    for plant in ("linear", "nonlinear"):
        row(
            f"PSO {plant}, tune() (J {ref['J_' + plant]:.8g} in the reference)",
            best["pso", plant],
            ref[plant],
            "reference",
        )
    row("PSO linear, one `dipcontrol tune --json` run (its seconds)", cli_seconds, ref["linear"], "reference")


def main() -> None:
    print(f"dipcontrol tuning benchmark: population {POP}, {GENS} generations, seed {SEED}")
    scored = scoring()
    kernels()
    best = end_to_end(scored)
    reference(best)


if __name__ == "__main__":
    main()
