"""Robustness analyses: region of attraction and Monte Carlo over parameter errors.

Both run the whole set of initial states or plant samples at once on the Numba batch
simulator (:func:`dipcontrol.sim.batch.simulate_batch`, fixed-step RK4, 1 ms by default).

Success rule (both analyses, and the exact check): "recovered" of :mod:`dipcontrol.analysis.metrics`
(after ``t_final`` seconds not fallen, left the track or diverged, and back within 1 cm of the
cart set-point with every angle within 0.5 deg of upright).

The largest recovered equal tilt ``theta1_0 = theta2_0`` is not read off the grid: the grid's
diagonal brackets it, then bisection on the exact simulator narrows it to ``tol_deg``
(:func:`dipcontrol.analysis.equal_tilt.max_equal_tilt`).

Both take any number of links N >= 2 (the Monte Carlo also N = 1): the grid's second axis tilts
links 2 .. N together (so its diagonal is the equal tilt of every link), and the Monte Carlo
perturbs the cart and every link.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dipcontrol import validation as check
from dipcontrol.analysis.equal_tilt import max_equal_tilt
from dipcontrol.control.contract import AffineLaw, Controller, require_controller
from dipcontrol.control.presets import paper_x0
from dipcontrol.control.state_feedback import StateFeedback
from dipcontrol.errors import ConfigError
from dipcontrol.model.params import Params, param_names
from dipcontrol.sim.outcome import recovered, settling_bands
from dipcontrol.sim.rig import RigEffects, effects_with_loose

PERTURBED = ("M", "m1", "m2", "L1", "L2", "l1", "l2", "J1", "J2", "b0", "b1", "b2")
"""Parameters of the double perturbed by the Monte Carlo analysis (relative errors, uniform in
+-spread); :func:`perturbed_names` for N links."""


def perturbed_names(n_links: int = 2) -> tuple[str, ...]:
    """The perturbed parameters of N links: all of :func:`~dipcontrol.model.params.param_names`
    but ``g`` (``PERTURBED`` for the double)."""
    return tuple(name for name in param_names(n_links) if name != "g")


def batch_law(controller: Controller) -> AffineLaw:
    """The law of ``controller`` for ``simulate_batch``.

    ConfigError for a controller that is no affine state-feedback law (LQG, NMPC, a schedule).
    """
    law = require_controller(controller).linear_law()
    if law is None:
        raise ConfigError(
            f"the batch analyses run a state-feedback law (a gain or a time-varying feedback); "
            f"{controller.name} ({type(controller).__name__}) is none: use dipcontrol.simulate run by run"
        )
    return law


def _check_rows(rows: int, t_final: float, dt: float, what: str, fix: str) -> None:
    """Refuse a batch of ``rows`` closed loops beyond the machine's memory or time."""
    check.check_memory(rows * check.BATCH_ROW_BYTES, what, fix)
    check.check_steps(rows * t_final / dt, what, f"{fix} or a larger dt")


@dataclass(frozen=True, eq=False)
class RoaResult:
    """Region of attraction over (theta1_0, theta2_0) (rad; degrees in the summary)."""

    controller: str
    u_max: float | None
    theta1: np.ndarray
    theta2: np.ndarray
    success: np.ndarray  # (grid, grid) bool, [i, j] for theta1[i], theta2[j]
    status: np.ndarray  # (grid, grid) batch status codes
    max_equal_tilt_deg: float
    t_final: float
    seconds: float
    inputs: dict[str, Any] = field(default_factory=dict)

    @property
    def grid(self) -> int:
        """The number of tilts per axis of the grid."""
        return len(self.theta1)

    @property
    def success_fraction(self) -> float:
        """The fraction of the grid's initial tilts that recovered, in [0, 1]."""
        return float(self.success.mean())

    @property
    def area_deg2(self) -> float:
        """Recovered area of the (theta1_0, theta2_0) plane, deg^2 (cells times cell area)."""
        d1 = np.rad2deg(self.theta1[1] - self.theta1[0])
        d2 = np.rad2deg(self.theta2[1] - self.theta2[0])
        return float(self.success.sum() * d1 * d2)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: controller, limits, largest equal tilt (deg), success fraction, grid, area."""
        return {
            "controller": self.controller,
            "u_max": self.u_max,
            "max_equal_tilt_deg": self.max_equal_tilt_deg,
            "success_fraction": self.success_fraction,
            "grid": self.grid,
            "seconds": self.seconds,
            "area_deg2": self.area_deg2,
            "t_final": self.t_final,
            "theta_max_deg": float(np.rad2deg(self.theta1[-1])),
            **self.inputs,
        }


def region_of_attraction(
    params: Params,
    controller: StateFeedback,
    grid: int = 101,
    max_angle_deg: float = 30.0,
    t_final: float = 10.0,
    dt: float = 1e-3,
    u_max: float | None = None,
    x_max: float | None = None,
    x_ref: Any = None,
    tol_deg: float = 0.01,
) -> RoaResult:
    """Simulate a grid x grid of initial tilts in [-max, max]^2 deg at once; bisect the diagonal.

    The first axis tilts link 1, the second links 2 .. N (N >= 2 links).
    """
    from dipcontrol.sim.batch import COMPLETED, BatchEffects, BatchLimits, simulate_batch

    if params.n_links < 2:
        raise ConfigError(
            "the region of attraction grid tilts link 1 against links 2 .. N and needs N >= 2 links; "
            "for the single use dipcontrol.analysis.equal_tilt.max_equal_tilt"
        )
    grid = check.count("grid", grid, 2)
    if not max_angle_deg > 0:
        raise ConfigError(f"max_angle_deg must be > 0, got {max_angle_deg!r}")
    _check_rows(grid * grid, t_final, dt, f"a {grid} x {grid} grid", "use a smaller grid")
    start = time.perf_counter()
    ns = 2 * params.n_links + 2
    ref = np.zeros(ns) if x_ref is None else np.asarray(x_ref, dtype=float)
    ctrl = controller.with_setpoint(ref)
    angles = np.deg2rad(np.linspace(-max_angle_deg, max_angle_deg, grid))
    t1, t2 = np.meshgrid(angles, angles, indexing="ij")
    x0 = np.zeros((grid * grid, ns))
    x0[:, 2], x0[:, 4::2] = t1.ravel(), t2.ravel()[:, None]
    res = simulate_batch(
        params,
        batch_law(ctrl),
        x0,
        t_final,
        dt=dt,
        effects=BatchEffects(sample_time=ctrl.sample_time),
        limits=BatchLimits(u_max=u_max, x_max=x_max),
    )
    ok = recovered(res.x_final, res.status == COMPLETED, ref).reshape(grid, grid)
    pos = angles >= 0
    tilt = max_equal_tilt(
        params,
        ctrl,
        angles[pos],
        np.diagonal(ok)[pos],
        t_final=t_final,
        u_max=u_max,
        x_max=x_max,
        tol_deg=tol_deg,
    )
    return RoaResult(
        controller=ctrl.name,
        u_max=u_max,
        theta1=angles,
        theta2=angles,
        success=ok,
        status=res.status.reshape(grid, grid),
        max_equal_tilt_deg=tilt,
        t_final=t_final,
        seconds=time.perf_counter() - start,
        inputs={"dt": dt, "x_max": x_max},
    )


@dataclass(frozen=True, eq=False)
class MonteCarloResult:
    """Outcome of N perturbed plants under one controller."""

    controller: str
    samples: int
    spread: float
    seed: int
    success: np.ndarray  # (N,) bool
    settling_time: np.ndarray  # (N,) s, NaN where not recovered
    peak_force: np.ndarray  # (N,) N
    params: np.ndarray  # (samples, 5N+3) sampled parameter rows (Params.as_tuple())
    seconds: float
    effects: dict[str, Any] = field(default_factory=dict)

    @property
    def success_rate(self) -> float:
        """The fraction of the perturbed plants that recovered, in [0, 1]."""
        return float(self.success.mean())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: the sampling, the success rate and percentiles of the settling times."""
        ts = self.settling_time[np.isfinite(self.settling_time)]

        def pct(a: np.ndarray, q: float) -> float | None:
            return float(np.percentile(a, q)) if a.size else None

        return {
            "controller": self.controller,
            "samples": self.samples,
            "spread": self.spread,
            "seed": self.seed,
            "success_rate": self.success_rate,
            "settling_time": {
                "median": pct(ts, 50),
                "p95": pct(ts, 95),
                "max": float(ts.max()) if ts.size else None,
            },
            "peak_force": {
                "median": pct(self.peak_force, 50),
                "p95": pct(self.peak_force, 95),
                "max": float(self.peak_force.max()),
            },
            "seconds": self.seconds,
            **self.effects,
        }


def sample_params(params: Params, samples: int, spread: float, seed: int) -> np.ndarray:
    """(samples, 5N+3) parameter rows with each of :func:`perturbed_names` scaled by
    U(1 - spread, 1 + spread)."""
    samples = check.count("samples", samples, 1)
    check.check_memory(
        samples * check.BATCH_ROW_BYTES,
        f"{samples} plant samples",
        "use fewer samples, or run them in chunks",
    )
    if not 0 <= spread < 1:
        raise ConfigError(f"spread must be in [0, 1) (a fraction, 0.05 = 5 %), got {spread!r}")
    names = list(param_names(params.n_links))  # the columns of as_tuple()
    rows = np.tile(np.asarray(params.as_tuple(), dtype=float), (samples, 1))
    rng = np.random.default_rng(seed)
    cols = [names.index(n) for n in perturbed_names(params.n_links)]
    rows[:, cols] *= rng.uniform(1 - spread, 1 + spread, (samples, len(cols)))
    return rows


def monte_carlo(
    params: Params,
    controller: StateFeedback,
    samples: int = 1000,
    spread: float = 0.05,
    seed: int = 0,
    x0: Any = None,
    t_final: float = 5.0,
    dt: float = 1e-3,
    u_max: float | None = None,
    x_max: float | None = None,
    *,
    effects: RigEffects | None = None,
    **deprecated: Any,
) -> MonteCarloResult:
    """Run ``controller`` (designed on the nominal ``params``) on ``samples`` perturbed plants.

    ``effects`` are the rig's (default none), at the controller period ``effects.sample_time``
    (s; default the controller's, else dt); each sample draws its own seeded sensor and force
    noise (velocities then by differences, :func:`~dipcontrol.sim.rig.velocity_estimate`), the
    seeds drawn from the run's ``seed``. ``x0`` defaults to the paper's (every link at 5 deg).
    Settling time: the band definition of :mod:`dipcontrol.analysis.metrics` (the last time any
    of cart error and the angles is outside :func:`~dipcontrol.sim.outcome.settling_bands`).
    The loose ``sample_time``, ``noise_std`` and ``delay`` of the previous release are
    deprecated (a :class:`DeprecationWarning`).
    """
    from dipcontrol.sim.batch import COMPLETED, BatchCosts, BatchEffects, BatchLimits, simulate_batch

    effects = effects_with_loose("monte_carlo", effects, deprecated, ("sample_time", "noise_std", "delay"))
    effects = RigEffects() if effects is None else effects
    start = time.perf_counter()
    rows = sample_params(params, samples, spread, seed)
    _check_rows(samples, t_final, dt, f"{samples} plant samples", "use fewer samples")
    x0 = paper_x0(params.n_links) if x0 is None else np.asarray(x0, dtype=float)
    ref = controller.x_ref
    band = settling_bands(x0, ref)
    sample_time = effects.sample_time
    if controller.sample_time is not None and sample_time not in (None, controller.sample_time):
        raise ConfigError(
            f"the controller was designed for a {controller.sample_time} s period; "
            f"sample_time {sample_time} s differs"
        )
    # one seed per plant sample, drawn from the run's seed: same seed, same result
    seeds = np.random.default_rng([seed, 1]).integers(0, 2**63 - 1, samples)
    per_row = dataclasses.replace(
        BatchEffects.of(effects), sample_time=sample_time or controller.sample_time, seed=seeds
    )
    res = simulate_batch(
        rows,
        batch_law(controller),
        x0,
        t_final,
        dt=dt,
        effects=per_row,
        limits=BatchLimits(u_max=u_max, x_max=x_max),
        costs=BatchCosts(band=band),
    )
    ok = recovered(res.x_final, res.status == COMPLETED, ref)
    settle = np.where(ok, res.last_outside[:, 0::2].max(axis=1), np.nan)
    return MonteCarloResult(
        controller=controller.name,
        samples=samples,
        spread=spread,
        seed=seed,
        success=ok,
        settling_time=settle,
        peak_force=res.max_abs_u,
        params=rows,
        seconds=time.perf_counter() - start,
        effects={
            "sample_time": sample_time,
            "delay": effects.delay,
            "noise_std": None if effects.noise_std is None else list(effects.noise_std),
        },
    )
