"""Multi-objective tuning of the LQR weights: the Pareto front, with the paper's designs on it.

The paper folds its design into one number (eq. (30)). :func:`pareto_front` instead searches
the same weights (:class:`~dipcontrol.tuning.search.SearchSpace`, ``paper`` or ``diagonal``,
log scaling) for the designs that no other design beats in every one of several objectives
(``FRONT_OBJECTIVES``), all measured on the nonlinear plant:

================  ==============  ========================================================
objective         column          definition
================  ==============  ========================================================
``settling``      ``settling_s``  the largest band settling time (the "band" definition of
                                  :data:`dipcontrol.sim.outcome.SETTLING_DEFINITIONS`: last entry
                                  into 2 % of the cart step / 0.5 deg) of cart, theta1 and
                                  theta2, from the paper's ``PAPER_X0`` to the set-point
                                  0.1 m; ``t_final`` if a signal is still outside at the end
``peak_force``    ``peak_force_N``  max ``|u|`` of that run (saturated at ``u_max``), N
``roa``           ``roa_deg``     the largest equal tilt ``theta1_0 = theta2_0`` from rest
                                  recovered to ``x = 0`` under ``u_max`` ("recovered",
                                  :func:`dipcontrol.sim.outcome.recovered`), deg, maximised
``effort``        ``effort_N2s``  ``int u^2 dt`` of that run, N^2 s (the run's J_optim
                                  effort term is ``R / 2`` times this)
``itse``          ``itse``        ``int t e^2 dt`` of that run, paper eq. (30)'s second term
                                  (``e^2`` = cart error^2 + theta1^2 + theta2^2: m^2 s^2 and
                                  rad^2 s^2 summed)
================  ==============  ========================================================

The run is the default ``dipcontrol run`` scenario (``t_final`` = 10 s, no track limit) with
that Q, R, simulated by :func:`dipcontrol.sim.batch.simulate_batch` (RK4, zero-order hold,
``dt`` = 1 ms; rows that settle to ``SETTLE_TOL`` stop early), the same run and definitions
as the single-objective ``settling`` objective of :mod:`.objectives`. ``dipcontrol run``
integrates the same loop with DOP853 and continuous feedback: its ``band_settling_time`` and
``max_abs_u`` agree to well within 1 % (``tests/test_pareto.py``).

Region of attraction: the batch score is :func:`~.objectives.max_recovered_tilt` (the tilt
grid, then batched bisections to 1/64 deg), which differs from the exact simulator by up to
about 0.1 deg (the 1 ms hold moves the boundary). The front's ``roa_deg`` is therefore
re-measured after the search by the routine ``dipcontrol analyze roa`` ends with
(:func:`dipcontrol.analysis.equal_tilt.max_equal_tilt`, DOP853, bisected to ``ROA_TOL_DEG``), the batch
value kept as ``roa_search_deg``; the front is then filtered again with the exact values.

Constraints: a candidate whose CARE has no stabilising solution, or whose run falls
(``|theta| > 90 deg``), leaves the track or diverges, is infeasible: its constraint value
``G > 0`` (pymoo's inequality constraint, 3 for no design, ``1 + (1 - t_end / t_final)`` for a
run that failed at ``t_end``), never a large objective value. pymoo ranks infeasible
candidates by ``G`` alone (the binary tournament and the survival compare constraint values
first), so their objective entries, a finite placeholder ``UNSCORED``, are never compared.

Optimiser: pymoo's NSGA-II, driven by ask/tell, each generation scored in one batch call.
NSGA-III and AGE-MOEA were not chosen: NSGA-III's reference directions pay off from four
objectives on, and with two or three NSGA-II's crowding distance spreads the front as well
with no extra parameter; AGE-MOEA's front-geometry estimate costs more per generation than
scoring does here.

The front is the non-dominated set of every feasible candidate scored (an archive over the
whole run, not only the last population, which NSGA-II's truncation can let slip). The
paper's LQR designs that lie in the search space (their other Q entries 1, every gene within
its bounds) are put into the initial population (``seed_designs``), so the front is at least
as good as each of them by construction; the others (pole placement, Q3 below the bounds, the
course report outside the paper space) are placed and compared honestly.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dipcontrol import validation as check
from dipcontrol.analysis.equal_tilt import max_equal_tilt
from dipcontrol.control.presets import CONTROLLER_PRESETS, PAPER_X0, controller_preset, paper_setpoint
from dipcontrol.control.state_feedback import StateFeedback
from dipcontrol.errors import ConfigError
from dipcontrol.model.linear import LinearModel
from dipcontrol.model.params import Params
from dipcontrol.model.plant import DoublePendulumCart
from dipcontrol.sim.closed_loop import PAPER_ERROR_WEIGHT
from dipcontrol.sim.outcome import SETTLING_DEFINITIONS, settling_bands
from dipcontrol.tuning.linear_batch import care_batch
from dipcontrol.tuning.objectives import (
    ROA_BISECTIONS,
    ROA_TILTS,
    SETTLE_TOL,
    equal_tilt_recovery,
    max_recovered_tilt,
    roa_tilts,
)
from dipcontrol.tuning.search import SPACES, SearchSpace

__all__ = [
    "FRONT_METHODS",
    "FRONT_OBJECTIVES",
    "ROA_TOL_DEG",
    "UNSCORED",
    "FrontObjective",
    "FrontObjectives",
    "FrontProgress",
    "FrontScores",
    "ParetoResult",
    "check_pick",
    "crowding_distance",
    "exact_roa",
    "front_point_name",
    "non_dominated",
    "pareto_front",
    "parse_objectives",
    "thin_front",
]

FRONT_METHODS = ("nsga2",)
#: Placeholder objective value of an infeasible candidate (pymoo never compares it).
UNSCORED = 1e10
#: Tolerance of the exact re-measurement of the front's region of attraction, deg (as
#: ``dipcontrol analyze roa``).
ROA_TOL_DEG = 0.01
_SIGNALS = (0, 2, 4)  # cart, theta1, theta2 in the state
_NO_DESIGN, _FAILED_RUN = 3.0, 1.0  # constraint values (see the module docstring)
#: Relative tolerance of "at least as good" between a design and a front point: a preset's
#: gain (SciPy's CARE) and the search's (the batched CARE) differ in the last digits.
COVER_RTOL = 1e-6


#: Start of the name of a controller taken from a Pareto front (``dipcontrol tune --method
#: nsga2``), e.g. "pareto point 3 of 41, pick knee, objectives settling,peak_force"; the
#: report recognises it.
FRONT_POINT_PREFIX = "pareto point "


@dataclass(frozen=True)
class FrontObjective:
    """One objective of the front: its name, CSV column, unit and sense (+1 min, -1 max)."""

    name: str
    column: str
    unit: str
    sense: int
    label: str


#: The objectives :func:`pareto_front` offers, by name (see the module docstring).
FRONT_OBJECTIVES: dict[str, FrontObjective] = {
    o.name: o
    for o in (
        FrontObjective("settling", "settling_s", "s", 1, "settling time, band (s)"),
        FrontObjective("peak_force", "peak_force_N", "N", 1, "peak force max |u| (N)"),
        FrontObjective("roa", "roa_deg", "deg", -1, "equal-tilt ROA (deg), larger is better"),
        FrontObjective("effort", "effort_N2s", "N^2 s", 1, "effort ∫u² dt (N² s)"),
        FrontObjective("itse", "itse", "m^2 s^2 + rad^2 s^2", 1, "ITSE ∫t e² dt"),
    )
}


def parse_objectives(objectives: str | Sequence[str]) -> tuple[str, ...]:
    """Objective names from ``"settling,peak_force"`` or a sequence: at least two, no repeats."""
    names = [n.strip() for n in (objectives.split(",") if isinstance(objectives, str) else objectives)]
    names = [n for n in names if n]
    unknown = [n for n in names if n not in FRONT_OBJECTIVES]
    if unknown:
        raise ConfigError(
            f"unknown objective(s) {', '.join(unknown)}; use two or more of {', '.join(FRONT_OBJECTIVES)}"
        )
    if len(set(names)) != len(names) or len(names) < 2:
        raise ConfigError(
            f"give at least two different objectives (of "
            f"{', '.join(FRONT_OBJECTIVES)}), got {','.join(names) or 'none'}"
        )
    return tuple(names)


def non_dominated(F: ArrayLike, against: ArrayLike | None = None) -> NDArray[np.bool_]:
    """Which rows of F (n, k) (all minimised) no other row dominates (<= everywhere, < once).

    With ``against`` (m, k), the rows of it count as the other rows instead. Equal rows do not
    dominate each other, so all of them are kept.
    """
    F = np.asarray(F, dtype=float)
    other = F if against is None else np.asarray(against, dtype=float)
    keep = np.ones(len(F), dtype=bool)
    if len(other) == 0:
        return keep
    chunk = max(1, 2_000_000 // (len(other) * F.shape[1]))
    for i in range(0, len(F), chunk):
        a = F[i : i + chunk, None, :]
        dominated = (np.all(other[None] <= a, axis=2) & np.any(other[None] < a, axis=2)).any(axis=1)
        keep[i : i + chunk] = ~dominated
    return keep


def crowding_distance(F: ArrayLike) -> NDArray[np.float64]:
    """NSGA-II's crowding distance of the rows of F (n, k): inf at each objective's extremes."""
    F = np.asarray(F, dtype=float)
    n, k = F.shape
    distance = np.zeros(n)
    for j in range(k):
        order = np.argsort(F[:, j], kind="stable")
        f = F[order, j]
        span = f[-1] - f[0]
        gap = np.full(n, np.inf)
        if n > 2:
            gap[1:-1] = (f[2:] - f[:-2]) / (span if span > 0 else 1.0)
        distance[order] += gap
    return distance


def thin_front(F: ArrayLike, size: int) -> NDArray[np.intp]:
    """Rows of F (n, k) to keep, at most ``size``: the most crowded are removed a few at a time
    (a tenth of the excess per round, the distances recomputed between rounds), extremes kept."""
    F = np.asarray(F, dtype=float)
    rows = np.arange(len(F))
    while len(rows) > size:
        excess = len(rows) - size
        d = crowding_distance(F[rows])
        drop = np.argsort(d, kind="stable")[: max(1, excess // 10)]
        rows = np.delete(rows, drop)
    return rows


@dataclass(frozen=True, eq=False)
class FrontScores:
    """Scores of n candidates for the objectives of a :class:`FrontObjectives`.

    Attributes
    ----------
    values : (n, k) objectives in their units (NaN where infeasible)
    F : (n, k) what is minimised: ``sense * values`` (``UNSCORED`` where infeasible)
    violation : (n,) constraint value G, 0 when feasible (see the module docstring)
    K : (n, 1, 6) gains (NaN rows where the CARE failed)
    status : (n,) "ok", "no_design" or the batch status of the failed run ("fell", ...)
    """

    values: NDArray[np.float64]
    F: NDArray[np.float64]
    violation: NDArray[np.float64]
    K: NDArray[np.float64]
    status: NDArray[np.str_]

    @property
    def feasible(self) -> NDArray[np.bool_]:
        return self.violation == 0


@dataclass(frozen=True, eq=False)
class FrontObjectives:
    """The batched multi-objective score: ``FrontObjectives(...)(Q, R) -> FrontScores``.

    Parameters
    ----------
    objectives : names of FRONT_OBJECTIVES (at least two)
    params : plant (default the paper's);  u_max : saturation, N (None: none; ``roa`` needs it)
    t_final : horizon of every run, s;  dt : RK4 step, s
    tilts : (m,) increasing equal tilts of ``roa``, rad (None: ``ROA_TILTS``)
    bisections : batched bisections of the ``roa`` bracket (0 .. 50)
    """

    objectives: tuple[str, ...]
    params: Params = field(default_factory=Params)
    u_max: float | None = None
    t_final: float = 10.0
    dt: float = 1e-3
    tilts: NDArray[np.float64] | None = None
    bisections: int = ROA_BISECTIONS
    linear: LinearModel = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "objectives", parse_objectives(self.objectives))
        if self.u_max is not None:
            check.positive("u_max", self.u_max, unit="N")
        check.positive("t_final", self.t_final, unit="s")
        check.positive("dt", self.dt, unit="s")
        if "roa" in self.objectives and self.u_max is None:
            raise ConfigError("objective roa needs a force limit; give u_max in N (e.g. --u-max 20)")
        object.__setattr__(self, "tilts", roa_tilts(self.tilts))
        check.count("bisections", self.bisections, 0)
        object.__setattr__(self, "linear", DoublePendulumCart(self.params).linearize())

    @property
    def specs(self) -> list[FrontObjective]:
        return [FRONT_OBJECTIVES[n] for n in self.objectives]

    def __call__(self, Q: ArrayLike, R: ArrayLike) -> FrontScores:
        """Score candidates: Q (n, 6) diagonals, R (n,) input weights (LQR by batched CARE)."""
        Q = np.asarray(Q, dtype=float)
        R = np.asarray(R, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != 6 or R.shape != (Q.shape[0],):
            raise ConfigError(f"Q must be (n, 6) diagonals and R (n,), got {Q.shape}, {R.shape}")
        care = care_batch(self.linear.A, self.linear.B, Q, R)
        return self.score_gains(care.K, designed=care.ok)

    def score_gains(self, K: ArrayLike, designed: ArrayLike | None = None) -> FrontScores:
        """Score gains K (n, 6) or (n, 1, 6) of ``u = -K (x - x_ref)``; ``designed`` (n,) False
        marks rows without a design (their K is ignored)."""
        from dipcontrol.sim.batch import COMPLETED, STATUS_NAMES, simulate_batch  # Numba: lazy

        K = np.asarray(K, dtype=float).reshape(-1, 1, 6)
        n = len(K)
        ok = np.ones(n, dtype=bool) if designed is None else np.asarray(designed, dtype=bool).copy()
        ok &= np.isfinite(K).all(axis=(1, 2))
        values = np.full((n, len(self.objectives)), np.nan)
        violation = np.where(ok, 0.0, _NO_DESIGN)
        status = np.where(ok, "ok", "no_design").astype("<U10")
        rows = np.flatnonzero(ok)
        if rows.size:
            x_ref = paper_setpoint()
            res = simulate_batch(
                self.params,
                K[rows],
                PAPER_X0,
                self.t_final,
                dt=self.dt,
                x_ref=x_ref,
                u_max=self.u_max,
                error_weight=PAPER_ERROR_WEIGHT,
                band=settling_bands(PAPER_X0, x_ref),
                settle_tol=SETTLE_TOL,
            )
            completed = res.status == COMPLETED
            failed = rows[~completed]
            violation[failed] = _FAILED_RUN + (1.0 - res.t_end[~completed] / self.t_final)
            status[failed] = [STATUS_NAMES[c] for c in res.status[~completed]]
            measured = {
                "settling": res.last_outside[:, _SIGNALS].max(axis=1),
                "peak_force": res.max_abs_u,
                "effort": res.effort,
                "itse": res.itse,
            }
            good = rows[completed]
            for j, name in enumerate(self.objectives):
                if name == "roa":
                    if good.size:
                        values[good, j] = np.rad2deg(
                            max_recovered_tilt(
                                self.params,
                                K[good],
                                self.tilts,
                                self.t_final,
                                self.dt,
                                self.u_max,
                                self.bisections,
                                settle_tol=SETTLE_TOL,
                            )
                        )
                else:
                    values[good, j] = measured[name][completed]
        feasible = violation == 0
        sense = np.array([s.sense for s in self.specs], dtype=float)
        F = np.where(feasible[:, None], values * sense, UNSCORED)
        return FrontScores(values=values, F=F, violation=violation, K=K, status=status)


def exact_roa(
    params: Params,
    K: ArrayLike,
    u_max: float,
    t_final: float = 10.0,
    dt: float = 1e-3,
    tilts: ArrayLike | None = None,
    tol_deg: float = ROA_TOL_DEG,
) -> float:
    """Largest equal tilt (deg) the gain K (6,) recovers on the exact simulator (DOP853).

    The bracket comes from the batch kernel on ``0, tilts`` (rad, default ``ROA_TILTS``); then
    :func:`dipcontrol.analysis.equal_tilt.max_equal_tilt` moves it until its ends agree with DOP853 and
    bisects to ``tol_deg``, as ``dipcontrol analyze roa`` does, balancing at ``x = 0`` under
    ``u_max`` (N) for ``t_final`` s.
    """
    K = np.asarray(K, dtype=float).reshape(1, 6)
    angles = np.r_[0.0, ROA_TILTS if tilts is None else np.asarray(tilts, dtype=float)]
    diagonal = equal_tilt_recovery(params, K, angles, t_final, dt, u_max)[0]
    ctrl = StateFeedback(K=K, x_ref=np.zeros(6), name="front-point")
    return max_equal_tilt(
        params, ctrl, angles, diagonal, t_final=t_final, u_max=u_max, x_max=None, tol_deg=tol_deg
    )


def check_pick(spec: str, objectives: Sequence[str]) -> str:
    """``spec`` if it is a pick of :meth:`ParetoResult.pick` for these objectives, else a
    one-line ConfigError (the range of a point number is checked against the front later)."""
    spec = str(spec).strip()
    kind, _, name = spec.partition(":")
    if spec == "knee" or spec.isdigit() or (kind in ("min", "max") and name in objectives):
        return spec
    raise ConfigError(
        f"pick must be knee, min:NAME, max:NAME (NAME one of "
        f"{', '.join(objectives)}) or a point number, got {spec!r}"
    )


def front_point_name(point: int, size: int, pick: str, objectives: Sequence[str]) -> str:
    """The controller name of a front point: it says which point of which front it is."""
    return f"{FRONT_POINT_PREFIX}{point} of {size}, pick {pick}, objectives {','.join(objectives)}"


@dataclass(frozen=True)
class FrontProgress:
    """Passed to the progress callback after every generation."""

    generation: int
    generations: int
    evaluations: int
    front_size: int
    seconds: float


@dataclass(frozen=True, eq=False)
class ParetoResult:
    """The front found by :func:`pareto_front` (SI units, angles in deg).

    Attributes
    ----------
    objectives : names;  method, seed, space, scaling, u_max, params : what was run
    Q : (m, 6) diagonals, R : (m,), K : (m, 1, 6) of the m front points, sorted by the first
        objective;  values : (m, k) their objectives in the units of FRONT_OBJECTIVES
    roa_search : (m,) the search's batch ROA (deg) of each point when ``roa`` was re-measured
        exactly (``values`` holds the exact one), else None
    designs : preset name -> its scores on the same definitions and how it compares (see
        :meth:`to_dict`)
    evaluations, generations, seconds (the search alone), check_seconds (designs, exact ROA),
    stop_reason ("generations" | "time_limit");  history : (g, 3) generation, evaluations,
    front size;  seeded : names of the designs put into the initial population
    """

    objectives: tuple[str, ...]
    method: str
    seed: int
    space: str
    scaling: str
    u_max: float | None
    t_final: float
    Q: NDArray[np.float64]
    R: NDArray[np.float64]
    K: NDArray[np.float64]
    values: NDArray[np.float64]
    roa_search: NDArray[np.float64] | None
    designs: dict[str, dict[str, Any]]
    evaluations: int
    generations: int
    seconds: float
    check_seconds: float
    stop_reason: str
    history: NDArray[np.float64]
    seeded: tuple[str, ...]
    dropped: int = 0

    @property
    def size(self) -> int:
        return len(self.R)

    @property
    def columns(self) -> list[str]:
        return [FRONT_OBJECTIVES[n].column for n in self.objectives]

    def pick(self, spec: str) -> int:
        """Row (0-based) of ``spec``: "knee", "min:NAME", "max:NAME" or a 1-based point number.

        The knee is the point nearest the ideal point (each objective's best over the front)
        after scaling every objective to [0, 1] over the front.
        """
        spec = check_pick(spec, self.objectives)
        if spec == "knee":
            F = self.values * np.array([FRONT_OBJECTIVES[n].sense for n in self.objectives])
            span = F.max(axis=0) - F.min(axis=0)
            scaled = (F - F.min(axis=0)) / np.where(span > 0, span, 1.0)
            return int(np.argmin(np.sqrt((scaled**2).sum(axis=1))))
        if spec.isdigit():
            point = int(spec)
            if not 1 <= point <= self.size:
                raise ConfigError(f"pick {point} is not a point of the front (1 .. {self.size})")
            return point - 1
        kind, _, name = spec.partition(":")
        column = self.values[:, self.objectives.index(name)]
        return int(np.argmin(column) if kind == "min" else np.argmax(column))

    def controller_spec(self, row: int, pick: str) -> dict[str, Any]:
        """The ``[controller]`` table (type lqr) of front row ``row``, named after the point."""
        return {
            "type": "lqr",
            "name": front_point_name(row + 1, self.size, pick, self.objectives),
            "Q": [float(q) for q in self.Q[row]],
            "R": float(self.R[row]),
        }

    def point(self, row: int) -> dict[str, Any]:
        """Front row ``row`` as a JSON-ready dict (point number 1-based)."""
        out: dict[str, Any] = {"point": row + 1}
        out.update({c: float(v) for c, v in zip(self.columns, self.values[row], strict=True)})
        if self.roa_search is not None:
            out["roa_search_deg"] = float(self.roa_search[row])
        out.update(Q=self.Q[row].tolist(), R=float(self.R[row]), K=self.K[row, 0].tolist())
        return out

    def csv_text(self) -> str:
        """``pareto.csv``: one row per point; objectives, Q (JSON list), R, K (JSON list)."""
        import csv
        import io
        import json

        head = (
            ["point", *self.columns]
            + (["roa_search_deg"] if self.roa_search is not None else [])
            + ["Q", "R", "K"]
        )
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(head)
        for i in range(self.size):
            p = self.point(i)
            writer.writerow(
                [
                    p["point"],
                    *(repr(p[c]) for c in head[1:-3]),
                    json.dumps(p["Q"]),
                    repr(p["R"]),
                    json.dumps(p["K"]),
                ]
            )
        return buf.getvalue()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (NaN becomes null through :func:`dipcontrol.formats.jsonable`)."""
        return {
            "method": self.method,
            "seed": self.seed,
            "space": self.space,
            "scaling": self.scaling,
            "u_max": self.u_max,
            "t_final": self.t_final,
            "objectives": [
                {
                    "name": n,
                    "column": FRONT_OBJECTIVES[n].column,
                    "unit": FRONT_OBJECTIVES[n].unit,
                    "sense": "min" if FRONT_OBJECTIVES[n].sense > 0 else "max",
                }
                for n in self.objectives
            ],
            "settling_definition": SETTLING_DEFINITIONS["band"],
            "simulator": "batch kernel, RK4 with a 1 ms zero-order hold, from the paper's x0 "
            "to the 0.1 m set-point"
            + (
                "; roa_deg re-measured on DOP853 (bisection to "
                f"{ROA_TOL_DEG} deg), roa_search_deg the batch value"
                if self.roa_search is not None
                else ""
            ),
            "front_size": self.size,
            "dropped_after_exact_roa": self.dropped,
            "front": [self.point(i) for i in range(self.size)],
            "paper_designs": self.designs,
            "seeded_designs": list(self.seeded),
            "evaluations": self.evaluations,
            "generations": self.generations,
            "seconds": self.seconds,
            "check_seconds": self.check_seconds,
            "stop_reason": self.stop_reason,
            "history": self.history.tolist(),
        }


# --- the search -------------------------------------------------------------------------


@functools.cache
def _front_problem() -> type:
    """A pymoo Problem class scoring the whole population in one call (pymoo loaded lazily)."""
    from pymoo.core.problem import Problem

    class FrontProblem(Problem):
        def __init__(
            self,
            lower: NDArray,
            upper: NDArray,
            n_obj: int,
            evaluate: Callable[[NDArray], tuple[NDArray, NDArray]],
        ) -> None:
            super().__init__(n_var=len(lower), n_obj=n_obj, n_ieq_constr=1, xl=lower, xu=upper)
            self.score = evaluate

        def _evaluate(self, X: NDArray, out: dict, *args: Any, **kwargs: Any) -> None:
            out["F"], G = self.score(X)
            out["G"] = G[:, None]

    return FrontProblem


def _design_genes(space: SearchSpace) -> dict[str, NDArray]:
    """Search coordinates of the paper's LQR designs that lie in ``space``."""
    linear = DoublePendulumCart(Params()).linearize()
    genes = list(SPACES[space.name])
    out = {}
    for name in CONTROLLER_PRESETS:
        weights = controller_preset(name, linear).weights
        if weights is None:
            continue
        q = np.diag(weights[0])
        z = np.r_[q[genes], weights[1]]
        others = np.delete(q, genes)
        if np.all(others == 1.0) and np.all(z >= space.lower) and np.all(z <= space.upper):
            out[name] = np.log10(z) if space.scaling == "log" else z
    return out


def _covers(front_F: NDArray, F: NDArray) -> NDArray[np.bool_]:
    """Rows of ``front_F`` (m, k) at least as good as ``F`` (k,) in every objective (all
    minimised), to ``COVER_RTOL``."""
    slack = COVER_RTOL * np.maximum(np.abs(F), 1e-300)
    return np.all(front_F <= F + slack, axis=1)


def _design_F(entry: dict[str, Any], score: FrontObjectives) -> NDArray[np.float64]:
    """The minimised objectives (k,) of a placed design (NaN if it has none)."""
    return np.array(
        [
            entry["values"].get(FRONT_OBJECTIVES[n].column, np.nan) * FRONT_OBJECTIVES[n].sense
            for n in score.objectives
        ],
        dtype=float,
    )


def _compare(front_F: NDArray, F: NDArray) -> dict[str, Any]:
    """How a design (F (k,), minimised) stands against the front (m, k): ``covered`` (a point is
    at least as good in every objective), ``on_front`` (a point equals it, to ``COVER_RTOL``)
    and ``dominated_by`` (the first ten point numbers at least as good and better somewhere)."""
    if not np.isfinite(F).all():
        return {"covered": False, "on_front": False, "dominated_by": None}
    covers = _covers(front_F, F)
    equal = covers & _covers(-front_F, -F)
    by = np.flatnonzero(covers & ~equal)
    return {
        "covered": bool(covers.any()),
        "on_front": bool(equal.any()),
        "dominated_by": [int(i) + 1 for i in by[:10]] if by.size else None,
    }


def pareto_front(
    objectives: str | Sequence[str] = ("settling", "peak_force"),
    population: int = 100,
    generations: int = 50,
    seed: int = 0,
    space: str = "paper",
    scaling: str = "log",
    *,
    lower: ArrayLike | None = None,
    upper: ArrayLike | None = None,
    u_max: float | None = None,
    params: Params | None = None,
    t_final: float = 10.0,
    dt: float = 1e-3,
    tilts: ArrayLike | None = None,
    bisections: int = ROA_BISECTIONS,
    seed_designs: bool = True,
    max_points: int | None = None,
    time_limit: float | None = None,
    progress: Callable[[FrontProgress], None] | None = None,
) -> ParetoResult:
    """NSGA-II search of the Pareto front of LQR weights on the nonlinear plant.

    Parameters
    ----------
    objectives : two or more of FRONT_OBJECTIVES, "settling,peak_force" or a sequence
    population : candidates per generation (>= 4);  generations : at most this many (>= 1)
    seed : seed of pymoo's generator and of the initial population
    space, scaling, lower, upper : the search space, as :class:`~.search.SearchSpace`
    u_max : force limit, N (saturation; ``roa`` requires it);  params : plant (default the
        paper's);  t_final : horizon, s;  dt : RK4 step, s
    tilts : (m,) equal tilts of ``roa``, rad;  bisections : its batched bisections
    seed_designs : put the paper's LQR designs that lie in the space into the first population
    max_points : the front is thinned to about this many points by crowding distance (None:
        ``population``), keeping for every placed design a point at least as good as it
    time_limit : stop after this many s of search;  progress : called after every generation

    Returns the :class:`ParetoResult`; its designs entry places every controller preset (the
    paper's and the course report's) on the same definitions. Raises ConfigError on bad input.
    """
    from pymoo.algorithms.moo.nsga2 import NSGA2

    population = check.count("population", population, 4)
    generations = check.count("generations", generations, 1)
    seed = check.count("seed", seed, 0)
    if max_points is not None:
        check.count("max_points", max_points, 2)
    if time_limit is not None:
        check.positive("time_limit", time_limit, unit="s")
    params = params if params is not None else Params()
    score = FrontObjectives(
        parse_objectives(objectives),
        params,
        u_max=u_max,
        t_final=t_final,
        dt=dt,
        tilts=tilts,
        bisections=bisections,
    )
    search_space = SearchSpace(space, scaling, lower, upper)
    steps = population * generations * t_final / dt
    if "roa" in score.objectives:
        steps *= len(score.tilts) + bisections + 1
    check.check_steps(
        steps,
        f"{population} x {generations} candidates on the nonlinear plant",
        "use a smaller population, fewer generations or a larger dt",
    )
    check.check_memory(
        population * check.BATCH_ROW_BYTES * len(score.tilts),
        f"a population of {population}",
        "use a smaller population",
    )

    k = len(score.objectives)
    # the non-dominated feasible candidates scored so far
    archive = {
        "Y": np.zeros((0, search_space.lower.size)),
        "F": np.zeros((0, k)),
        "values": np.zeros((0, k)),
        "K": np.zeros((0, 1, 6)),
    }
    front_F = np.zeros((0, k))
    front_size = 0
    evaluations = 0

    def evaluate(Y: NDArray) -> tuple[NDArray, NDArray]:
        nonlocal evaluations, front_F, front_size
        evaluations += len(Y)
        s = score(*search_space.weights(Y))
        ok = s.feasible
        new_F = s.F[ok]
        keep_new = non_dominated(new_F) & non_dominated(new_F, front_F)
        keep_old = non_dominated(front_F, new_F[keep_new])
        for key, arr in (("Y", Y), ("F", s.F), ("values", s.values), ("K", s.K)):
            archive[key] = np.concatenate((archive[key][keep_old], arr[ok][keep_new]))
        front_F = archive["F"]
        front_size = len(front_F)
        return s.F, s.violation

    lo, hi = search_space.bounds()
    rng = np.random.default_rng(seed)
    start_genes = lo + rng.random((population, len(lo))) * (hi - lo)
    seeded = _design_genes(search_space) if seed_designs else {}
    for i, genes in enumerate(list(seeded.values())[:population]):
        start_genes[i] = genes
    problem = _front_problem()(lo, hi, len(score.objectives), evaluate)
    algorithm = NSGA2(pop_size=population, sampling=start_genes, eliminate_duplicates=True)
    algorithm.setup(problem, seed=seed)

    start = time.perf_counter()
    history = []
    stop_reason = "generations"
    for generation in range(1, generations + 1):
        pop = algorithm.ask()
        algorithm.evaluator.eval(problem, pop)
        algorithm.tell(infills=pop)
        elapsed = time.perf_counter() - start
        history.append((generation, evaluations, front_size))
        if progress is not None:
            progress(FrontProgress(generation, generations, evaluations, front_size, elapsed))
        if generation < generations and time_limit is not None and elapsed >= time_limit:
            stop_reason = "time_limit"
            break
    seconds = time.perf_counter() - start

    check_start = time.perf_counter()
    if len(archive["Y"]) == 0:
        raise ConfigError(
            "no candidate of the search stabilised the plant from the paper's "
            "initial state; widen the bounds or raise --u-max"
        )
    _, unique = np.unique(archive["Y"], axis=0, return_index=True)
    Y, F, values, K = (archive[key][np.sort(unique)] for key in ("Y", "F", "values", "K"))
    designs = _place_designs(score, params)
    rows = thin_front(F, population if max_points is None else max_points)
    # a design the thinning uncovered gets back one archive point at least as good as it
    for entry in designs.values():
        d = _design_F(entry, score)
        if np.isfinite(d).all() and not _covers(F[rows], d).any():
            rows = np.r_[rows, np.flatnonzero(_covers(F, d))[:1]]
    Y, values, K = Y[rows], values[rows], K[rows]
    sense = np.array([s.sense for s in score.specs], dtype=float)
    roa_search = None
    dropped = 0
    if "roa" in score.objectives:
        j = score.objectives.index("roa")
        roa_search = values[:, j].copy()
        values[:, j] = [exact_roa(params, g, score.u_max, t_final, dt, score.tilts) for g in K]
        keep = non_dominated(values * sense)
        dropped = int((~keep).sum())
        Y, values, K, roa_search = Y[keep], values[keep], K[keep], roa_search[keep]
    order = np.lexsort((values * sense)[:, ::-1].T)
    Y, values, K = Y[order], values[order], K[order]
    roa_search = None if roa_search is None else roa_search[order]
    Q, R = search_space.weights(Y)
    for entry in designs.values():
        entry.update(_compare(values * sense, _design_F(entry, score)))
    return ParetoResult(
        objectives=score.objectives,
        method="nsga2",
        seed=seed,
        space=space,
        scaling=scaling,
        u_max=None if u_max is None else float(u_max),
        t_final=float(t_final),
        Q=Q,
        R=R,
        K=K,
        values=values,
        roa_search=roa_search,
        designs=designs,
        evaluations=evaluations,
        generations=len(history),
        seconds=seconds,
        check_seconds=time.perf_counter() - check_start,
        stop_reason=stop_reason,
        history=np.array(history, dtype=float),
        seeded=tuple(seeded),
        dropped=dropped,
    )


def _place_designs(score: FrontObjectives, params: Params) -> dict[str, dict[str, Any]]:
    """Every controller preset scored on the front's definitions (ROA exactly, as the front)."""
    names = list(CONTROLLER_PRESETS)
    K = np.stack([controller_preset(n, score.linear).K for n in names])
    s = score.score_gains(K)
    out = {}
    for i, name in enumerate(names):
        vals = {
            FRONT_OBJECTIVES[o].column: float(v) for o, v in zip(score.objectives, s.values[i], strict=True)
        }
        if "roa" in score.objectives and s.feasible[i]:
            vals["roa_search_deg"] = vals["roa_deg"]
            vals["roa_deg"] = exact_roa(params, K[i], score.u_max, score.t_final, score.dt, score.tilts)
        out[name] = {
            "values": vals,
            "status": str(s.status[i]),
            "stabilises": bool(s.feasible[i]),
            "description": CONTROLLER_PRESETS[name],
        }
    return out
