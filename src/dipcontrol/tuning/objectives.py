"""Objectives of the LQR weight search, each scoring a whole population of (Q, R) at once.

The one objective layer of :mod:`dipcontrol.tuning`: the single-objective search
(:mod:`.search`) minimises one :class:`Objective`, and the Pareto front (:mod:`.pareto`)
picks several named terms of the same evaluation (:meth:`Objective.run_gains`). The
objectives, plants and the ranking of infeasible candidates are defined in the Notes of
:class:`Objective`; measurements and the reasons behind these choices are in
``docs/design/tuning.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from dipcontrol import validation as check
from dipcontrol.analysis.equal_tilt import bisect_recovery, max_equal_tilt, recovery_bracket
from dipcontrol.analysis.evaluation import OVERSHOOT_LIMIT, SETTLING_LIMIT
from dipcontrol.blas import one_blas_thread
from dipcontrol.control.presets import paper_setpoint, paper_x0
from dipcontrol.control.state_feedback import StateFeedback
from dipcontrol.errors import ConfigError
from dipcontrol.model.linear import LinearModel
from dipcontrol.model.params import Params
from dipcontrol.model.plant import plant_for
from dipcontrol.sim.closed_loop import paper_error_weight
from dipcontrol.sim.outcome import band_entry, recovered, settling_bands
from dipcontrol.tuning.linear_batch import CareBatch, care_batch, j_optim_terms

if TYPE_CHECKING:
    from dipcontrol.sim.batch import BatchResult

__all__ = [
    "FAILED",
    "INFEASIBLE",
    "OBJECTIVES",
    "PLANTS",
    "ROA_BISECTIONS",
    "ROA_SETTLING_MARGIN",
    "ROA_TILTS",
    "ROA_TOL_DEG",
    "SETTLE_TOL",
    "Objective",
    "Scores",
    "equal_tilt_recovery",
    "linear_response",
    "max_recovered_tilt",
    "roa_tilts",
]

OBJECTIVES = ("j_optim", "itse", "quadratic", "settling", "roa")
"""The objectives an :class:`Objective` can score (defined in its Notes)."""
PLANTS = ("linear", "nonlinear")
"""The plants candidates can be scored on."""

FAILED = 1e10
"""Score of a failed candidate, and the base score of one that misses a requirement."""
INFEASIBLE = 1e6
"""Base score of a candidate that misses a requirement (its violation is added)."""

SETTLE_TOL = 1e-6
"""A nonlinear row stops as settled once every |error| and |velocity| is below this (SI)."""

_CHUNK_SAMPLES = 250_000  # candidate-samples of the linear response held at once (~8 MB)
_TERM_OF = {
    "j_optim": "j_optim",
    "itse": "itse",
    "quadratic": "quadratic",
    "settling": "settling_time",
    "roa": "neg_max_equal_tilt_deg",
}

ROA_TILTS = np.deg2rad(np.arange(1.0, 41.0))
"""Equal tilts theta1_0 = theta2_0 the ``roa`` objective tries by default: 1, 2, ... 40 deg."""
ROA_SETTLING_MARGIN = 0.01
"""The roa search asks for settling within ``SETTLING_LIMIT`` minus this, s: its zero-order
hold at 1 ms settled 1.5 ms earlier than DOP853 with continuous feedback on the boundary."""
ROA_BISECTIONS = 6
"""Batched bisections of the bracket by default: 1 deg / 2^6, a 0.016 deg resolution."""
ROA_TOL_DEG = 0.01
"""Tolerance of the exact (DOP853) bisection of the equal-tilt ROA, deg (as ``dipcontrol
analyze roa``)."""


def roa_tilts(tilts: ArrayLike | None) -> NDArray[np.float64]:
    """The equal tilts (m,) an ``roa`` score tries, rad, read-only (None: ``ROA_TILTS``)."""
    arr = np.array(ROA_TILTS if tilts is None else tilts, dtype=float)
    if (
        arr.ndim != 1
        or arr.size == 0
        or not np.isfinite(arr).all()
        or arr[0] <= 0
        or np.any(np.diff(arr) <= 0)
    ):
        raise ConfigError(f"tilts must be increasing angles > 0 in rad, got {tilts!r}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Scores:
    """Scores of n candidates.

    Attributes
    ----------
    value : (n,) what the optimiser minimises: the objective, ``INFEASIBLE + violation`` or
        ``FAILED`` (always finite)
    objective : (n,) the objective itself (NaN where it could not be computed, and for
        ``roa`` where the constraints are missed: the tilts are not run then)
    terms : name -> (n,) everything computed: ``effort`` (``R/2 int u^2 dt``), ``itse``,
        ``j_optim``, ``quadratic``, ``settling_time`` (s), ``max_angle`` (rad), ``max_abs_u``
        (N), on the nonlinear plant ``u_squared_integral`` (N^2 s) and for ``roa``
        ``max_equal_tilt_deg``, as the objective and constraints needed them (NaN on failed
        rows)
    K : (n, 1, 2N+2) gains (NaN rows where the CARE failed)
    failed : (n,) bool;  violation : (n,) relative excess over the constraints (0 = feasible)
    """

    value: NDArray[np.float64]
    objective: NDArray[np.float64]
    terms: dict[str, NDArray[np.float64]]
    K: NDArray[np.float64]
    failed: NDArray[np.bool_]
    violation: NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Objective:
    """A batched objective: ``Objective(...)(Q, R) -> Scores``.

    Parameters
    ----------
    name : str, optional
        One of ``OBJECTIVES``; default ``"j_optim"``.
    plant : {"linear", "nonlinear"} or None, optional
        The plant the candidates are scored on. None (default): ``"nonlinear"`` for ``roa``
        (which needs it), ``"linear"`` otherwise.
    params : Params, optional
        The plant's physical parameters, N links (2N+2 states); default ``Params()`` (the
        paper's double).
    u_max : float, optional
        Force limit (N): a constraint on the linear plant, a saturation on the nonlinear one;
        None: none (``roa`` requires one).
    requirements : bool, optional
        Add Table II (settling < 3 s, ``|angle| <= 20 deg``) as constraints.
    x0 : ndarray, shape (2N+2,), optional
        Initial state; default the paper's (every link at 5 deg,
        :func:`~dipcontrol.control.presets.paper_x0`).
    x_ref : ndarray, shape (2N+2,), optional
        Set-point; default the paper's (the cart at 0.1 m).
    t_final : float, optional
        Horizon of every time-domain evaluation (s); default 10.
    dt : float, optional
        RK4 step of the nonlinear plant and sample step of the linear response (s); default 1e-3.
    tilts : ndarray, shape (m,), optional
        Increasing equal tilts > 0 that ``roa`` tries (rad); None: ``ROA_TILTS``.
    bisections : int, optional
        Batched bisections of ``roa``'s bracket on ``tilts``, 0 to 50.

    Attributes
    ----------
    linear : LinearModel
        The upright linearisation on which every gain is designed.

    Notes
    -----
    A candidate is a diagonal ``Q`` (2N+2 entries) and a scalar ``R``; its gain ``K`` comes from
    :func:`~dipcontrol.tuning.linear_batch.care_batch` on the upright linearisation. The run it
    is scored on starts from the paper's ``PAPER_X0`` (for N links every link at 5 deg) with the
    cart set-point ``x_ref = [0.1, 0, ..., 0]``, error ``z = x - x_ref``. The objectives
    (``OBJECTIVES``):

    - ``j_optim``: paper eq. (30), ``1/2 int R u^2 dt + int t e^2 dt`` with
      ``e^2 = z[0]^2 + z[2]^2 + z[4]^2`` (cart error, theta1, theta2; every angle for N links).
    - ``itse``: the second term of eq. (30) alone.
    - ``quadratic``: ``int (z'Qz + R u^2) dt``, which for the candidate's own LQR gain is
      ``z(0)' S z(0)`` (twice the paper's ``J_lqr``, eq. (28)).
    - ``settling``: the settling time (s), the last time any of cart error, theta1, theta2 is
      outside its band (:func:`dipcontrol.sim.outcome.settling_bands`).
    - ``roa``: on the nonlinear plant, ``u_max`` required: minus the largest equal tilt
      ``theta1_0 = theta2_0`` (deg) recovered under the force limit
      (:func:`max_recovered_tilt`), subject to settling within ``3 s - ROA_SETTLING_MARGIN``
      from the paper's initial state.

    The plants (``PLANTS``): ``linear``, exact and infinite-horizon (closed forms; the settling
    time and peaks from the exact sampled response, :func:`linear_response`); ``nonlinear``,
    :func:`dipcontrol.sim.batch.simulate_batch` (RK4 at step ``dt``, force saturated at
    ``u_max``).

    Constraints and failures become one finite number any optimiser can rank
    (``Scores.value``): the objective if feasible; ``INFEASIBLE + violation`` if not (the sum
    of relative excesses over Table II's settling < 3 s and ``|theta_i| <= 20 deg`` with
    ``requirements``, and over ``u_max`` on the linear plant); ``FAILED`` for a candidate
    without a design or whose run fell or diverged.
    """

    name: str = "j_optim"
    plant: str | None = None
    params: Params = field(default_factory=Params)
    u_max: float | None = None
    requirements: bool = False
    x0: NDArray[np.float64] | None = None
    x_ref: NDArray[np.float64] | None = None
    t_final: float = 10.0
    dt: float = 1e-3
    tilts: NDArray[np.float64] | None = None
    bisections: int = ROA_BISECTIONS
    linear: LinearModel = field(init=False)

    def __post_init__(self) -> None:
        if self.name not in OBJECTIVES:
            raise ConfigError(f"unknown objective {self.name!r}; use one of {', '.join(OBJECTIVES)}")
        if self.plant is None:
            object.__setattr__(self, "plant", "nonlinear" if self.name == "roa" else "linear")
        if self.plant not in PLANTS:
            raise ConfigError(f"unknown plant {self.plant!r}; use one of {', '.join(PLANTS)}")
        if self.u_max is not None:
            check.positive("u_max", self.u_max, unit="N")
        check.positive("t_final", self.t_final, unit="s")
        check.positive("dt", self.dt, unit="s")
        if self.name == "roa":
            if self.plant != "nonlinear":
                raise ConfigError(
                    "objective roa needs the nonlinear plant (a linear loop "
                    "recovers any tilt); use plant='nonlinear'"
                )
            if self.u_max is None:
                raise ConfigError("objective roa needs a force limit; give u_max in N (e.g. --u-max 20)")
        object.__setattr__(self, "tilts", roa_tilts(self.tilts))
        if (
            isinstance(self.bisections, bool)
            or not isinstance(self.bisections, (int, np.integer))
            or not 0 <= self.bisections <= 50
        ):
            raise ConfigError(f"bisections must be a whole number in 0 .. 50, got {self.bisections!r}")
        n_links = self.params.n_links
        defaults = {"x0": paper_x0(n_links), "x_ref": paper_setpoint(n_links)}
        for key in ("x0", "x_ref"):
            given = getattr(self, key)
            arr = np.array(defaults[key] if given is None else given, dtype=float)
            if arr.shape != (self.n_states,) or not np.isfinite(arr).all():
                raise ConfigError(f"{key} must be {self.n_states} finite numbers, got {given!r}")
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
        linear = plant_for(self.params).linearize()
        drift = linear.A @ (self.x_ref - linear.x_eq)
        if np.abs(drift).max() > 1e-12 * max(1.0, np.abs(linear.A).max()):
            raise ConfigError(
                "x_ref must be an equilibrium of the upright linearisation "
                "(a cart position with zero angles and velocities)"
            )
        object.__setattr__(self, "linear", linear)

    def warm_up(self) -> None:
        """Load the compiled batch kernel (from Numba's cache, or compile it) before a timed
        search: score two candidates over two steps. The linear plant needs nothing."""
        if self.plant == "nonlinear":
            dataclasses.replace(self, t_final=2 * self.dt)(np.ones((2, self.n_states)), np.ones(2))

    @property
    def n_states(self) -> int:
        """States of the plant, 2 N + 2."""
        return 2 * self.params.n_links + 2

    @property
    def needs_response(self) -> bool:
        """Whether a time response is needed (settling, roa, Table II, or a force limit)."""
        return (
            self.name in ("settling", "roa")
            or self.requirements
            or (self.plant == "linear" and self.u_max is not None)
        )

    def __call__(self, Q: ArrayLike, R: ArrayLike) -> Scores:
        """Score candidates: Q (n, 2N+2) diagonals, R (n,) input weights.

        BLAS runs on one thread meanwhile (threadpoolctl): the stacked products of the
        sampled response are tiny (``docs/design/tuning.md``).
        """
        with one_blas_thread():
            return self._score(Q, R)

    def design(self, Q: ArrayLike, R: ArrayLike) -> CareBatch:
        """LQR designs of candidates Q (n, 2N+2) diagonals, R (n,) on :attr:`linear` (batched CARE;
        a row without a stabilising solution has ``ok`` False, never an exception)."""
        Q = np.asarray(Q, dtype=float)
        R = np.asarray(R, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != self.n_states or R.shape != (Q.shape[0],):
            raise ConfigError(
                f"Q must be (n, {self.n_states}) diagonals and R (n,), got {Q.shape}, {R.shape}"
            )
        return care_batch(self.linear.A, self.linear.B, Q, R)

    def _score(self, Q: ArrayLike, R: ArrayLike) -> Scores:
        Q = np.asarray(Q, dtype=float)
        R = np.asarray(R, dtype=float)
        care = self.design(Q, R)
        n = Q.shape[0]
        good = np.flatnonzero(care.ok)
        args = (Q[good], R[good], care.K[good], care.S[good])
        part, part_failed, part_violation = {}, np.zeros(0, dtype=bool), np.zeros(0)
        if good.size and self.plant == "linear":
            part, part_failed, part_violation = self._linear(*args, care.poles[good])
        elif good.size:
            part, part_failed, part_violation = self._nonlinear(*args)
        terms = {}
        for key, values in part.items():
            terms[key] = np.full(n, np.nan)
            terms[key][good] = values
        failed = ~care.ok
        failed[good] = part_failed
        violation = np.zeros(n)
        violation[good] = part_violation
        objective = terms.get(_TERM_OF[self.name], np.full(n, np.nan))
        failed |= ~np.isfinite(objective) & (violation == 0)  # infeasible: ranked by violation
        value = np.where(failed, FAILED, np.where(violation > 0, INFEASIBLE + violation, objective))
        return Scores(
            value=value,
            objective=objective,
            terms=terms,
            K=care.K,
            failed=failed,
            violation=np.where(failed, np.nan, violation),
        )

    def _linear(
        self, Q: NDArray, R: NDArray, K: NDArray, S: NDArray, poles: NDArray
    ) -> tuple[dict[str, NDArray], NDArray, NDArray]:
        A, B = self.linear.A, self.linear.B
        z0 = self.x0 - self.x_ref
        terms: dict[str, NDArray] = {}
        if self.name in ("j_optim", "itse"):
            jt = j_optim_terms(A, B, K, R, z0, np.diag(paper_error_weight(self.n_states)), poles=poles)
            terms.update(effort=jt.effort, itse=jt.itse, j_optim=jt.effort + jt.itse)
        if self.name == "quadratic":
            terms["quadratic"] = np.einsum("i,nij,j->n", z0, S, z0)
        violation = np.zeros(len(R))
        if self.needs_response:
            terms.update(
                linear_response(A - B @ K, K, z0, settling_bands(self.x0, self.x_ref), self.t_final, self.dt)
            )
            if self.requirements:
                violation += _excess(terms["settling_time"], SETTLING_LIMIT)
                violation += _excess(terms["max_angle"], OVERSHOOT_LIMIT)
            if self.u_max is not None:
                violation += _excess(terms["max_abs_u"], self.u_max)
        return terms, np.zeros(len(R), dtype=bool), violation

    def _nonlinear(
        self, Q: NDArray, R: NDArray, K: NDArray, S: NDArray
    ) -> tuple[dict[str, NDArray], NDArray, NDArray]:
        from dipcontrol.sim.batch import COMPLETED, FELL  # Numba: load on first use

        run, res = self.run_gains(K, Q, R)
        effort = 0.5 * R * run["u_squared_integral"]
        terms = {"effort": effort, "itse": run["itse"], "j_optim": effort + run["itse"], **run}
        completed = res.status == COMPLETED
        missed_angle = self.requirements & (res.status == FELL)
        violation = np.zeros(len(R))
        if "settling_time" in terms and (self.requirements or self.name == "roa"):
            limit = SETTLING_LIMIT - (ROA_SETTLING_MARGIN if self.name == "roa" else 0.0)
            violation += _excess(terms["settling_time"], limit) + missed_angle
        if self.name == "roa":  # only candidates that meet the constraints need the tilts
            rows = np.flatnonzero(completed & (violation == 0))
            tilt = np.full(len(R), np.nan)
            if rows.size:
                tilt[rows] = self.batch_max_tilt_deg(K[rows])
            terms.update(max_equal_tilt_deg=tilt, neg_max_equal_tilt_deg=-tilt)
        return terms, ~(completed | missed_angle), violation

    def run_gains(
        self, K: ArrayLike, Q: NDArray | None = None, R: NDArray | None = None
    ) -> tuple[dict[str, NDArray[np.float64]], BatchResult]:
        """The nonlinear runs of gains K (n, 1, 2N+2) from ``x0`` to ``x_ref``: one batch call.

        ``u = -K (x - x_ref)`` saturated at ``u_max``, RK4 with step ``dt`` over ``t_final``; a
        row stops early when it falls (past 20 deg with ``requirements``, else 90 deg), leaves
        the track, diverges or settles to ``SETTLE_TOL``. Q (n, 2N+2), R (n,) are needed for the
        ``quadratic`` objective only.

        Returns the terms (n,) ``itse`` (paper eq. (30)'s second term), ``max_abs_u`` (N),
        ``quadratic`` (objective ``quadratic`` only), ``settling_time`` (s; ``t_final`` for a
        row stopped unsettled; only when :attr:`needs_response`) and ``u_squared_integral``
        (``int u^2 dt``, N^2 s), and the :class:`~dipcontrol.sim.batch.BatchResult`.
        """
        from dipcontrol.sim.batch import (  # Numba: load on first use
            COMPLETED,
            AffineLaw,
            BatchCosts,
            BatchLimits,
            simulate_batch,
        )

        quadratic = self.name == "quadratic"
        band = settling_bands(self.x0, self.x_ref) if self.needs_response else None
        res = simulate_batch(
            self.params,
            AffineLaw(K=np.asarray(K, dtype=float).reshape(-1, 1, self.n_states), x_ref=self.x_ref),
            self.x0,
            self.t_final,
            dt=self.dt,
            limits=BatchLimits(
                u_max=self.u_max,
                fall_angle=OVERSHOOT_LIMIT if self.requirements else np.pi / 2,
                settle_tol=SETTLE_TOL,
            ),
            costs=BatchCosts(
                error_weight=paper_error_weight(self.n_states),
                q_diag=Q if quadratic else None,
                r=R if quadratic else None,
                band=band,
            ),
        )
        terms = {"itse": res.itse, "max_abs_u": res.max_abs_u}
        if quadratic:
            terms["quadratic"] = res.quadratic
        if band is not None:
            # A row stopped before t_final without settling has not settled within the horizon.
            completed = res.status == COMPLETED
            terms["settling_time"] = np.where(completed, res.last_outside[:, 0::2].max(axis=1), self.t_final)
        terms["u_squared_integral"] = res.effort
        return terms, res

    def batch_max_tilt_deg(self, K: ArrayLike) -> NDArray[np.float64]:
        """Largest equal tilt (n,) each gain K (n, 1, 2N+2) recovers on the batch kernel, deg:
        :func:`max_recovered_tilt` on ``tilts`` with ``bisections``, under ``u_max``."""
        return np.rad2deg(
            max_recovered_tilt(
                self.params,
                K,
                self.tilts,
                self.t_final,
                self.dt,
                self.u_max,
                self.bisections,
                settle_tol=SETTLE_TOL,
            )
        )

    def exact_max_tilt_deg(self, K: ArrayLike, tol_deg: float = ROA_TOL_DEG) -> float:
        """Largest equal tilt (deg) the gain K (1, 2N+2) recovers on the exact simulator (DOP853).

        The bracket comes from the batch kernel on ``0, tilts`` (no early stops); then
        :func:`dipcontrol.analysis.equal_tilt.max_equal_tilt` moves it until its ends agree
        with DOP853 and bisects to ``tol_deg``, as ``dipcontrol analyze roa`` does, balancing
        at ``x = 0`` under ``u_max`` (N) for ``t_final`` s.
        """
        K = np.asarray(K, dtype=float).reshape(1, self.n_states)
        angles = np.r_[0.0, self.tilts]
        diagonal = equal_tilt_recovery(self.params, K, angles, self.t_final, self.dt, self.u_max)[0]
        ctrl = StateFeedback(K=K, x_ref=np.zeros(self.n_states), name="roa-check")
        return max_equal_tilt(
            self.params,
            ctrl,
            angles,
            diagonal,
            t_final=self.t_final,
            u_max=self.u_max,
            x_max=None,
            tol_deg=tol_deg,
        )


def equal_tilt_recovery(
    params: Params,
    K: ArrayLike,
    tilts: ArrayLike,
    t_final: float,
    dt: float,
    u_max: float | None,
    settle_tol: float | None = None,
) -> NDArray[np.bool_]:
    """Which equal tilts each gain recovers to ``x = 0``.

    Parameters
    ----------
    params : Params
        The plant.
    K : array_like, shape (n, 2N+2) or (n, 1, 2N+2)
        Gains.
    tilts : array_like, shape (m,)
        Equal initial tilts ``theta1_0 = ... = thetaN_0`` (rad).
    t_final : float
        Horizon (s).
    dt : float
        RK4 step (s).
    u_max : float or None
        Saturation (N); None: none.
    settle_tol : float, optional
        Passed to :func:`~dipcontrol.sim.batch.simulate_batch` (stop settled rows early).

    Returns
    -------
    ndarray of bool, shape (n, m)
        True where gain i recovers tilt j.

    Notes
    -----
    One ``simulate_batch`` call of ``n * m`` rows from rest at ``[0, 0, a, 0, a, 0]`` (every link
    at ``a``); success
    by :func:`dipcontrol.sim.outcome.recovered` at ``t_final``.
    """
    K = np.asarray(K, dtype=float).reshape(-1, 2 * params.n_links + 2)
    tilts = np.asarray(tilts, dtype=float)
    n, m = len(K), len(tilts)
    return _recovers(
        params, np.repeat(K, m, axis=0), np.tile(tilts, n), t_final, dt, u_max, settle_tol
    ).reshape(n, m)


def max_recovered_tilt(
    params: Params,
    K: ArrayLike,
    tilts: ArrayLike,
    t_final: float,
    dt: float,
    u_max: float | None,
    bisections: int = 0,
    settle_tol: float | None = None,
) -> NDArray[np.float64]:
    """Largest equal tilt each gain recovers, rad (n,): grid bracket, then batched bisection.

    The bracket is the last tilt of the run of recovered ``tilts`` from the first one (0 if
    the first fails) and the next tilt, as :func:`dipcontrol.analysis.equal_tilt.recovery_bracket` takes
    it; then ``bisections`` halvings of every open bracket at once, one ``simulate_batch``
    call of one row per candidate each. A row whose every tilt recovers keeps the last tilt.
    Arguments as for :func:`equal_tilt_recovery`.
    """
    K = np.asarray(K, dtype=float).reshape(-1, 2 * params.n_links + 2)
    tilts = np.asarray(tilts, dtype=float)
    ok = equal_tilt_recovery(params, K, tilts, t_final, dt, u_max, settle_tol)
    lo, hi, open_ = recovery_bracket(ok, tilts)
    rows = np.flatnonzero(open_)
    if rows.size:
        lo[rows] = bisect_recovery(
            lambda j, tilt: _recovers(params, K[rows[j]], tilt, t_final, dt, u_max, settle_tol),
            lo[rows],
            hi[rows],
            bisections,
        )
    return lo


def _recovers(
    params: Params,
    K: NDArray,
    tilt: NDArray,
    t_final: float,
    dt: float,
    u_max: float | None,
    settle_tol: float | None,
) -> NDArray[np.bool_]:
    """Row i: does gain K[i] (2N+2,) recover the equal tilt tilt[i] (rad)? One batch call."""
    from dipcontrol.sim.batch import COMPLETED, AffineLaw, BatchLimits, simulate_batch  # Numba: on first use

    x0 = np.zeros((len(tilt), 2 * params.n_links + 2))
    x0[:, 2::2] = np.asarray(tilt, dtype=float)[:, None]
    limits = BatchLimits(u_max=u_max, settle_tol=settle_tol)
    res = simulate_batch(params, AffineLaw(K=K), x0, t_final, dt=dt, limits=limits)
    return recovered(res.x_final, res.status == COMPLETED, np.zeros(x0.shape[1]))


def _excess(value: NDArray, limit: float) -> NDArray:
    """Relative excess ``max(0, value / limit - 1)`` (NaN counts as a miss of 1)."""
    return np.nan_to_num(np.maximum(value / limit - 1.0, 0.0), nan=1.0)


def linear_response(
    Acl: NDArray, K: NDArray, z0: NDArray, band: NDArray, t_final: float, dt: float
) -> dict[str, NDArray]:
    """Settling time, peak angle and peak force of ``z' = Acl z``, ``u = -K z`` from ``z0``.

    Parameters
    ----------
    Acl : (n, ns, ns) Hurwitz closed loops (1/s), ns = 2N+2;  K : (n, 1, ns) gains
    z0 : (ns,) error state;  band : (ns,) settling bands on ``|z_i|`` (the positions 0, 2, ...)
    t_final : horizon, s;  dt : largest sample step, s (the grid divides t_final evenly)

    Returns
    -------
    ``settling_time`` (n,) s: the last time any of ``|z0|, |z2|, ..., |z2N|`` exceeds its band
    (interpolated linearly into the band; 0 if never outside, t_final if outside at the end);
    ``max_angle`` (n,) rad and ``max_abs_u`` (n,) N: peaks over the samples.
    """
    n, ns = Acl.shape[0], Acl.shape[1]
    signals = list(range(0, ns, 2))  # cart, theta1, ..., thetaN in the state
    n_sig = len(signals)
    n_steps = max(1, math.ceil(t_final / dt - 1e-9))
    h = t_final / n_steps
    n_samples = n_steps + 1
    m = math.isqrt(n_samples - 1) + 1  # samples per block
    n_blocks = -(-n_samples // m)
    step = scipy.linalg.expm(Acl * h)
    powers = np.empty((n, m, ns, ns))  # exp(Acl i h), i = 0 .. m-1
    powers[:, 0] = np.eye(ns)
    for i in range(1, m):
        powers[:, i] = powers[:, i - 1] @ step
    block_step = powers[:, -1] @ step
    outputs = np.concatenate((np.eye(ns)[signals][None].repeat(n, 0), -K), axis=1)
    # Output p ([z0, z2, ..., z2N, u]) at offset i from a block start z is G[p, :, i] . z.
    G = (outputs[:, None] @ powers).transpose(0, 2, 3, 1).copy()  # (n, N+2, ns, m)
    signal_band = band[signals]

    starts = np.empty((n, n_blocks, ns))
    z = np.broadcast_to(z0, (n, ns)).copy()
    for j in range(n_blocks):
        starts[:, j] = z
        z = np.einsum("nab,nb->na", block_step, z)
    peak = np.zeros((n, n_sig + 1))
    last = np.full((n, n_sig), -1)
    chunk = max(1, _CHUNK_SAMPLES // (n * m))  # blocks per chunk, bounding the memory
    for j in range(0, n_blocks, chunk):
        first = j * m
        y = np.abs(starts[:, None, j : j + chunk] @ G).reshape(n, n_sig + 1, -1)[..., : n_samples - first]
        peak = np.maximum(peak, y.max(axis=2))
        outside = y[:, :n_sig] > signal_band[:, None]
        latest = first + y.shape[2] - 1 - np.argmax(outside[..., ::-1], axis=2)
        last = np.where(outside.any(axis=2), latest, last)

    # Band entry between sample k (outside) and k + 1 (inside), from exact states at both.
    k = np.clip(last, 0, n_samples - 2)
    rows = np.arange(n)[:, None]
    z_k = np.einsum("nsab,nsb->nsa", powers[rows, k % m], starts[rows, k // m])
    y_k = np.abs(z_k[:, np.arange(n_sig), signals])
    y_next = np.abs(np.einsum("nab,nsb->nsa", step, z_k)[:, np.arange(n_sig), signals])
    entry = band_entry(k * h, (k + 1) * h, y_k, y_next, signal_band)
    settling = np.where(last < 0, 0.0, np.where(last >= n_samples - 1, t_final, entry))
    return {
        "settling_time": settling.max(axis=1),
        "max_angle": peak[:, 1:n_sig].max(axis=1),
        "max_abs_u": peak[:, n_sig],
    }
