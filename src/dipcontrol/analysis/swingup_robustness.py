"""How robust a tracked swing-up plan is: the ten perturbation cases and a Monte Carlo.

:func:`robustness_cases` runs the issue's ten perturbations with the controller designed on the
nominal plant and the simulated plant (or loop) perturbed; a case succeeds when the run ends
"stabilized" at the plan's end state and never leaves the track.
:func:`robustness_cases_batch` runs the same cases on the batch kernel (a fast proxy for weight
searches) and :func:`monte_carlo_swingup` runs the plan's tracker on many plants with parameter
errors at once (:func:`dipcontrol.sim.batch.simulate_batch` with the TVLQR as ``feedback``).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from dipcontrol.control.time_varying import TimeVaryingFeedback
from dipcontrol.model.params import Params
from dipcontrol.model.plant import plant_for
from dipcontrol.planning.plan import Plan
from dipcontrol.sim import RigEffects, simulate

if TYPE_CHECKING:
    from dipcontrol.sim.batch import BatchEffects

EXCURSION_TOL = 5e-4
"""Resolution of the worst track excursion of a batch (bisection on the kernel's band test), m."""


def _scaled(p: Params, **factors: float) -> Params:
    return dataclasses.replace(p, **{k: getattr(p, k) * f for k, f in factors.items()})


def robustness_case_list(params: Params) -> list[tuple[str, Params, np.ndarray, RigEffects | None]]:
    """The ten cases: (name, simulated plant, initial-angle offset (2N+2,), rig effects or None).

    For N links every link is perturbed alike (all masses with the cart's, all lengths, all
    inertias, every angle tilted; noise of 1 mrad on every angle).
    """
    n = params.n_links

    def every(factor: float, *fields: str) -> dict[str, float]:
        return {f"{a}{i}": factor for a in fields for i in range(1, n + 1)}

    zero = np.zeros(2 * n + 2)
    tilt = zero.copy()
    tilt[2::2] = 0.05
    sampled = RigEffects(sample_time=0.005)
    return [
        ("masses +20%", _scaled(params, M=1.2, **every(1.2, "m")), zero, None),
        ("masses -20%", _scaled(params, M=0.8, **every(0.8, "m")), zero, None),
        ("lengths +10%", _scaled(params, **every(1.1, "L", "l")), zero, None),
        ("J x2", _scaled(params, **every(2.0, "J")), zero, None),
        ("initial angles +0.05 rad", params, tilt, None),
        ("5 ms sampling", params, zero, sampled),
        ("delay 5 ms", params, zero, RigEffects(sample_time=0.005, delay=0.005)),
        ("delay 10 ms", params, zero, RigEffects(sample_time=0.005, delay=0.010)),
        ("delay 20 ms", params, zero, RigEffects(sample_time=0.005, delay=0.020)),
        (
            "sensor noise 0.1 mm, 1 mrad",
            params,
            zero,
            RigEffects(sample_time=0.005, noise_std=(1e-4, *(1e-3,) * n), seed=0),
        ),
    ]


def robustness_cases(
    plan: Plan,
    controller: TimeVaryingFeedback | None = None,
    t_final: float | None = None,
    estimator: bool = True,
) -> list[dict[str, Any]]:
    """Run the ten perturbations (controller designed on the plan's plant); one dict per case.

    Each: ``case``, ``status``, ``success`` (stabilized at the plan's end, on the track),
    ``max_abs_u`` (N), ``max_abs_x`` (m), ``estimator`` (what gave the law its velocities).
    With ``estimator`` (default) the sensor-noise case runs the law on the estimate of an
    :class:`~dipcontrol.estimation.ekf.ExtendedKalmanFilter` designed for that noise at the loop's 5 ms
    (output feedback, as the issue asks); without, on finite-difference velocities.
    """
    from dipcontrol.estimation.ekf import ExtendedKalmanFilter
    from dipcontrol.estimation.output_feedback import OutputFeedback

    ctrl = controller if controller is not None else plan.controller()
    t_final = plan.T + 3.0 if t_final is None else t_final
    rows = []
    for name, params, dx0, effects in robustness_case_list(plan.params):
        law, how = (
            ctrl,
            "true state" if effects is None or not effects.sensor_effects else "finite differences",
        )
        if estimator and effects is not None and effects.noise_std is not None:
            V = np.square(np.maximum(effects.noise_std, 1e-6))
            law = OutputFeedback(ctrl, ExtendedKalmanFilter(plan.params, V, effects.sample_time))
            how = "extended Kalman filter"
        run = simulate(
            plant_for(params),
            law,
            plan.x0 + dx0,
            t_final,
            u_max=plan.u_max,
            x_max=plan.x_max,
            fall_angle=None,
            effects=effects,
        )
        rows.append(
            {
                "case": name,
                "status": run.status,
                "success": run.status == "stabilized",
                "max_abs_u": float(np.abs(run.u).max()),
                "max_abs_x": float(np.abs(run.x[:, 0]).max()),
                "estimator": how,
            }
        )
    return rows


def _batch_runner(
    plan: Plan,
    controller: TimeVaryingFeedback,
    t_final: float,
    dt: float,
    rows: np.ndarray,
    x0: np.ndarray,
    effects: BatchEffects | None = None,
) -> Any:
    """A function of an optional cart band (m) that runs the batch of a tracked plan."""
    from dipcontrol.sim.batch import BatchCosts, BatchLimits, simulate_batch

    limits = BatchLimits(u_max=plan.u_max, x_max=plan.x_max, fall_angle=np.inf)

    def run(cart_band: float | None = None) -> Any:
        band = None if cart_band is None else np.array([cart_band] + [np.inf] * (plan.x0.size - 1))
        return simulate_batch(
            rows,
            controller.linear_law(),
            x0,
            t_final,
            dt=dt,
            effects=effects,
            limits=limits,
            costs=BatchCosts(band=band),
        )

    return run


def worst_excursion(run: Any, x_max: float | None, first: Any, tol: float = EXCURSION_TOL) -> float:
    """Largest ``|x|`` (m) over a batch's rows, to ``tol``, by bisection on its cart band test.

    ``run(band)`` runs the batch with the cart band ``band`` (its ``last_outside[:, 0] > 0``
    where ``|x| > band`` at some step end); ``first`` is the run without a band. A row that
    left the track went past ``x_max``, so the answer is then ``x_max`` (reached).
    """
    from dipcontrol.sim.batch import LEFT_TRACK

    if x_max is not None and np.any(first.status == LEFT_TRACK):
        return float(x_max)
    lo, hi = 0.0, float(x_max) if x_max is not None else 10.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if np.any(run(mid).last_outside[:, 0] > 0):
            lo = mid
        else:
            hi = mid
    return hi


@dataclass(frozen=True, eq=False)
class SwingUpMonteCarlo:
    """A tracked plan on ``samples`` plants with parameter errors (batch kernel, RK4, ZOH at ``dt``).

    Attributes
    ----------
    samples, spread, seed : plants, relative error (uniform in +-spread) and its seed
    success : (n,) bool, "recovered" at the plan's end state after ``t_final`` (not left the track)
    status : (n,) batch status names;  peak_force : (n,) largest applied |u|, N
    worst_abs_x : largest |x| over all rows, m (to :data:`EXCURSION_TOL`; ``x_max`` if one left)
    params : (n, 5N+3) the sampled parameter rows;  t_final, dt : s;  seconds : wall time, s
    """

    samples: int
    spread: float
    seed: int
    success: np.ndarray
    status: tuple[str, ...]
    peak_force: np.ndarray
    worst_abs_x: float
    params: np.ndarray
    t_final: float
    dt: float
    seconds: float

    @property
    def success_rate(self) -> float:
        """The fraction of the perturbed swing-ups that succeeded, in [0, 1]."""
        return float(self.success.mean())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: the sampling, the success rate, the count of each status, the worst cases."""
        counts = {name: self.status.count(name) for name in sorted(set(self.status))}
        return {
            "samples": self.samples,
            "spread": self.spread,
            "seed": self.seed,
            "success_rate": self.success_rate,
            "successes": int(self.success.sum()),
            "status_counts": counts,
            "worst_abs_x": self.worst_abs_x,
            "worst_abs_u": float(self.peak_force.max()),
            "t_final": self.t_final,
            "dt": self.dt,
            "seconds": self.seconds,
        }


def monte_carlo_swingup(
    plan: Plan,
    controller: TimeVaryingFeedback | None = None,
    samples: int = 100,
    spread: float = 0.05,
    seed: int = 0,
    t_final: float | None = None,
    dt: float = 1e-3,
) -> SwingUpMonteCarlo:
    """Run the plan's tracker (designed on the nominal plant) on ``samples`` perturbed plants at once.

    The parameters of :data:`dipcontrol.analysis.robustness.PERTURBED` are scaled by U(1 - spread,
    1 + spread) (:func:`~dipcontrol.analysis.robustness.sample_params`); every row starts at the plan's
    start, saturated at ``u_max``, on the track ``x_max``, with no fall angle; ``t_final``
    default ``T + 3`` s. Success: "recovered" (:func:`dipcontrol.sim.outcome.recovered`) at the
    plan's end state, windings included.
    """
    from dipcontrol.analysis.robustness import sample_params
    from dipcontrol.sim.batch import COMPLETED, STATUS_NAMES
    from dipcontrol.sim.outcome import recovered

    clock = time.perf_counter()
    ctrl = controller if controller is not None else plan.controller()
    t_final = plan.T + 3.0 if t_final is None else float(t_final)
    rows = sample_params(plan.params, samples, spread, seed)
    run = _batch_runner(plan, ctrl, t_final, dt, rows, plan.x0)
    first = run()
    ok = recovered(first.x_final, first.status == COMPLETED, plan.x_goal)
    worst = worst_excursion(run, plan.x_max, first)
    return SwingUpMonteCarlo(
        samples=rows.shape[0],
        spread=float(spread),
        seed=int(seed),
        success=ok,
        status=tuple(STATUS_NAMES[c] for c in first.status),
        peak_force=first.max_abs_u,
        worst_abs_x=worst,
        params=rows,
        t_final=t_final,
        dt=dt,
        seconds=time.perf_counter() - clock,
    )


def robustness_cases_batch(
    plan: Plan,
    controller: TimeVaryingFeedback | None = None,
    t_final: float | None = None,
    dt: float = 1e-3,
    excursions: bool = True,
) -> list[dict[str, Any]]:
    """The ten cases of :func:`robustness_case_list` on the batch kernel (two calls; a fast proxy).

    The plant cases run with the law held over steps of ``dt`` (RK4), the sampled ones at 5 ms
    with their delay and (finite-difference velocity) sensor noise, as the rig loop does for a
    state-feedback controller. Same keys as :func:`robustness_cases` (``max_abs_x`` to
    :data:`EXCURSION_TOL`; NaN with ``excursions=False``, which skips the bisection).
    """
    from dipcontrol.sim.batch import COMPLETED, STATUS_NAMES, BatchEffects
    from dipcontrol.sim.outcome import recovered

    ctrl = controller if controller is not None else plan.controller()
    t_final = plan.T + 3.0 if t_final is None else float(t_final)
    cases = robustness_case_list(plan.params)
    out: dict[str, dict[str, Any]] = {}
    for sampled in (False, True):
        group = [c for c in cases if (c[3] is not None) == sampled]
        rows = np.array([c[1].as_tuple() for c in group], dtype=float)
        x0 = plan.x0 + np.array([c[2] for c in group])
        effects = BatchEffects.of([c[3] for c in group]) if sampled else None
        run = _batch_runner(plan, ctrl, t_final, dt, rows, x0, effects)
        first = run()
        ok = recovered(first.x_final, first.status == COMPLETED, plan.x_goal)
        for i, (name, *_rest) in enumerate(group):
            if not excursions:
                out[name] = {
                    "case": name,
                    "status": STATUS_NAMES[first.status[i]],
                    "success": bool(ok[i]),
                    "max_abs_u": float(first.max_abs_u[i]),
                    "max_abs_x": float("nan"),
                }
                continue
            single = _batch_runner(
                plan,
                ctrl,
                t_final,
                dt,
                rows[i : i + 1],
                x0[i : i + 1],
                BatchEffects.of(group[i][3]) if sampled else None,
            )
            res_i = single()
            out[name] = {
                "case": name,
                "status": STATUS_NAMES[first.status[i]],
                "success": bool(ok[i]),
                "max_abs_u": float(first.max_abs_u[i]),
                "max_abs_x": worst_excursion(single, plan.x_max, res_i),
            }
    return [out[c[0]] for c in cases]


def swingup_robustness(
    plan: Plan,
    controller: TimeVaryingFeedback | None = None,
    samples: int = 100,
    spread: float = 0.05,
    seed: int = 0,
    t_final: float | None = None,
) -> tuple[dict[str, Any], SwingUpMonteCarlo]:
    """The ten cases (exact simulators, EKF in the noise case) and the batch Monte Carlo of a plan.

    Returns the JSON-ready summary (``cases``, ``cases_passed``, ``monte_carlo``,
    ``worst_abs_x`` (m) and ``worst_abs_u`` (N) over the cases and the Monte Carlo) and the
    :class:`SwingUpMonteCarlo` (for its plot).
    """
    ctrl = controller if controller is not None else plan.controller()
    cases = robustness_cases(plan, ctrl, t_final=t_final)
    mc = monte_carlo_swingup(plan, ctrl, samples=samples, spread=spread, seed=seed, t_final=t_final)
    summary = {
        "cases": cases,
        "cases_passed": sum(c["success"] for c in cases),
        "monte_carlo": mc.to_dict(),
        "worst_abs_x": max(mc.worst_abs_x, *(c["max_abs_x"] for c in cases)),
        "worst_abs_u": max(float(mc.peak_force.max()), *(c["max_abs_u"] for c in cases)),
        "u_max": plan.u_max,
        "x_max": plan.x_max,
    }
    return summary, mc
