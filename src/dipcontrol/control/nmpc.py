"""Nonlinear model-predictive control in real time: balance and track under hard limits.

At every sample ``t_j = j Ts`` the controller solves, from the measured state ``x(t_j)``,

    min  sum_{k=0}^{N-1} e_k' Q e_k + R (u_k - ur_k)^2  +  e_N' P e_N  +  rho1 s + rho2 s^2
    s.t. x_0 = x(t_j),   x_{k+1} = Phi(x_k, u_k)             (k = 0..N-1)
         |u_k| <= u_max,  |x_k[0]| <= x_max - x_margin + s,  s >= 0        (k = 1..N)

with ``e_k = x_k - r_k`` and ``r_k, ur_k`` the reference at ``t_j + k Ts`` (a constant set-point,
or a swing-up :class:`~dipcontrol.planning.plan.Plan`, after whose end its end state holds), and
applies ``u_0`` with a zero-order hold for one period. ``Phi`` is classical RK4 with
``substeps`` steps per period on the CasADi expressions of :mod:`dipcontrol.model.casadi_model` (the
one SymPy derivation). ``P`` defaults to the solution of the discrete algebraic Riccati equation
of the zero-order-hold linearisation at upright (:class:`~dipcontrol.control.state_feedback.DLQR` of the
same Q, R, Ts): without active constraints the NMPC then reproduces that LQR near upright.

**Hard limits.** The force bound is a hard bound on the decision variables: the solution never
asks for more than ``u_max``. The track bound is softened by one slack ``s`` with an exact
(L1, ``rho1``) and a quadratic (``rho2``) penalty, so that the problem stays feasible from a
state where no force can keep the cart inside; when a feasible solution exists the L1 penalty
makes ``s = 0``. The constraint acts at the shooting nodes (every ``Ts``); ``x_margin`` (m)
keeps the cart's path between nodes inside.

**Solvers** (``solver``):

- ``"daqp"`` (default), ``"qpoases"``, ``"qrqp"``, ``"osqp"``: Gauss-Newton SQP on the
  multiple-shooting problem, condensed to a dense QP in the N forces and the slack. One CasADi
  Function call (an SX Function of one node mapped over the horizon, built once and cached,
  compiled to machine code with ``jit``) evaluates RK4 and its Jacobians at every node; NumPy
  condenses (:func:`condense`, N small matrix products) and the named CasADi ``conic`` plugin
  solves the QP. ``max_iter = 1`` is the real-time iteration (one QP per sample, warm-started
  by shifting the last solution); more iterations stop when the largest force step is below
  ``tol`` (N).
- ``"sqpmethod"`` (exact Hessian, qrqp), ``"ipopt"``: CasADi's ``nlpsol`` on the same
  multiple-shooting NLP (one track slack per node), warm-started by shifting (the reference
  solvers of the benchmark; ``max_iter`` goes to the solver). fatrop was tried and refused the
  problem's structure (its automatic structure detection does not accept the slack).

**Warm start and determinism.** The previous solution, shifted by the samples elapsed, is the
next linearisation point. A call at a time not after the previous call's (a new run from
``t = 0``) resets the warm start and the statistics, so that repeated runs are identical. At such
a cold start the forces of the discrete LQR closed loop (balancing) or the plan's forces
(tracking) are the initial guess and up to ``max_iter_cold`` iterations are spent (a rig computes
this before it starts the clock).

**Failure.** A failed solve (solver status, non-finite result or an exception from the solver)
never raises: the controller applies the shifted previous solution while it has one, else the
LQR (``-K (x - x_ref)``, clipped to ``u_max``), and records which in :attr:`NMPC.stats`.

**Statistics.** Every call records its time (s), wall time of the whole call (s), SQP iterations,
QP iterations, status and fallback; :meth:`NMPC.statistics` summarises them (median, p95, max in
ms, against the sample period) and :meth:`NMPC.describe` carries the summary and the per-step
solve times, so that a :class:`~dipcontrol.sim.Trajectory` records them.

CasADi is imported lazily: ``import dipcontrol`` does not import it.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from dipcontrol import validation as check
from dipcontrol.blas import one_blas_thread
from dipcontrol.control.state_feedback import DLQR
from dipcontrol.errors import ConfigError, DesignError
from dipcontrol.model.linear import LinearModel
from dipcontrol.model.params import Params
from dipcontrol.model.plant import DoublePendulumCart
from dipcontrol.validation import check_weights

if TYPE_CHECKING:  # a plan is read through params, T, x_goal, state_at and force_at only
    from dipcontrol.planning.plan import Plan

#: QP solvers of the condensed Gauss-Newton SQP (CasADi conic plugins).
QP_SOLVERS = ("daqp", "qpoases", "qrqp", "osqp")
#: NLP solvers (CasADi nlpsol plugins) on the multiple-shooting NLP.
NLP_SOLVERS = ("sqpmethod", "ipopt")
SOLVERS = QP_SOLVERS + NLP_SOLVERS
#: Largest horizon (the condensed QP is dense: its construction grows as N^3).
MAX_HORIZON = 200
#: Default weights on [x, xdot, theta1, theta1dot, theta2, theta2dot] (SI units) and R.
DEFAULT_Q = (20.0, 1.0, 50.0, 1.0, 50.0, 1.0)
DEFAULT_R = 0.05


@dataclass
class StepRecord:
    """Per-step records of one run (lists, one entry per controller call)."""

    t: list[float] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)
    sqp_iterations: list[int] = field(default_factory=list)
    qp_iterations: list[int] = field(default_factory=list)
    status: list[str] = field(default_factory=list)
    fallback: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class SolveStatistics:
    """Summary of the per-step solve times of a run (ms) against the sample period.

    ``steps`` controller calls; ``median_ms``, ``p95_ms``, ``max_ms`` of the wall time of a call
    (linearisation, QP or NLP, warm-start bookkeeping: everything between measurement and force);
    ``over_period`` calls slower than ``sample_time_ms``; ``fallbacks`` calls that applied the
    shifted previous solution or the LQR; ``statuses`` count per solver status; iterations per
    call (mean and max).
    """

    solver: str
    steps: int
    sample_time_ms: float
    median_ms: float
    p95_ms: float
    max_ms: float
    over_period: int
    fallbacks: int
    statuses: dict[str, int]
    mean_sqp_iterations: float
    max_sqp_iterations: int
    mean_qp_iterations: float

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _pct(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if values.size else float("nan")


class NMPC:
    """Nonlinear MPC following :class:`dipcontrol.control.contract.Controller` (see the module docstring).

    Parameters
    ----------
    params : the plant the controller predicts with
    horizon : N, shooting intervals (the prediction covers N Ts seconds)
    sample_time : Ts, controller period, s
    Q : (6, 6) or diagonal (6,) state weight (default :data:`DEFAULT_Q`); R : force weight, 1/N^2
    P : (6, 6) terminal weight; default the DARE solution of the ZOH linearisation at upright
    u_max : force bound |u| <= u_max (N), None for none
    x_max : track bound |x| <= x_max (m), None for none; ``x_margin`` (m) is kept inside it
    plan : optional swing-up :class:`~dipcontrol.planning.plan.Plan` to track (from t = 0)
    x_ref : (6,) set-point when balancing (default upright at x = 0); with a plan, its end state
    substeps : RK4 steps per period in the prediction model
    solver : one of :data:`SOLVERS`
    max_iter : SQP iterations per sample (1: real-time iteration); for an NLP solver its limit
    max_iter_cold : iterations at a cold start (t = 0 of a run)
    tol : stop the SQP when the largest force step is below tol (N)
    rho1, rho2 : L1 and quadratic penalty of the track slack (per m, per m^2)
    jit : compile the linearisation with the system's C compiler (QP solvers; falls back to
        CasADi's virtual machine when that fails; ``describe()["compiled"]`` says which ran)
    name : label
    """

    def __init__(
        self,
        params: Params | None = None,
        horizon: int = 25,
        sample_time: float = 0.02,
        Q: Any = None,
        R: Any = None,
        P: Any = None,
        u_max: float | None = 20.0,
        x_max: float | None = 0.5,
        x_margin: float = 0.005,
        plan: Plan | None = None,
        x_ref: Any = None,
        substeps: int = 2,
        solver: str = "daqp",
        max_iter: int = 1,
        max_iter_cold: int = 20,
        tol: float = 1e-6,
        rho1: float = 1e4,
        rho2: float = 1e4,
        jit: bool = True,
        name: str = "nmpc",
    ) -> None:
        self.params = params if params is not None else Params()
        self.horizon = check.count("horizon", horizon, minimum=1)
        if self.horizon > MAX_HORIZON:
            raise ConfigError(
                f"horizon {horizon} is more than the {MAX_HORIZON} steps the dense "
                "condensed QP allows; use a longer sample_time"
            )
        self._Ts = float(check.positive("sample_time", sample_time, unit="s"))
        self.substeps = check.count("substeps", substeps, minimum=1)
        Qm, Rm = check_weights(DEFAULT_Q if Q is None else Q, DEFAULT_R if R is None else R, 6)
        self.Q, self.R = Qm, float(Rm[0, 0])
        self.u_max = check.positive("u_max", u_max, allow_none=True, unit="N")
        self.x_max = check.positive("x_max", x_max, allow_none=True, unit="m")
        self.x_margin = float(check.positive("x_margin", x_margin, allow_zero=True, unit="m"))
        if self.x_max is not None and self.x_margin >= self.x_max:
            raise ConfigError(f"x_margin {x_margin} m must be smaller than x_max {x_max} m")
        if solver not in SOLVERS:
            raise ConfigError(f"unknown NMPC solver {solver!r}; use one of {', '.join(SOLVERS)}")
        self.solver = solver
        self.max_iter = check.count("max_iter", max_iter, minimum=1)
        self.max_iter_cold = max(self.max_iter, check.count("max_iter_cold", max_iter_cold, minimum=1))
        self.tol = float(check.positive("tol", tol, unit="N"))
        self.rho1 = float(check.positive("rho1", rho1))
        self.rho2 = float(check.positive("rho2", rho2))
        if not isinstance(jit, bool):
            raise ConfigError(f"jit must be true or false, got {jit!r}")
        self.jit = jit
        self.name = str(name)
        self.plan = plan
        if plan is not None and plan.params != self.params:
            raise ConfigError("the plan was made for other plant parameters than the NMPC's")
        lin = DoublePendulumCart(self.params).linearize()
        self.lqr = DLQR(lin, self.Q, self.R, self._Ts, name=f"{self.name}-fallback-lqr")
        if P is None:
            self.P = self.lqr.S
        else:
            self.P, _ = check_weights(P, 1.0, 6)
        if plan is not None:
            ref = plan.x_goal if x_ref is None else check.state("x_ref", x_ref)
            self._shift = ref - plan.x_goal
            if np.any(self._shift[[1, 3, 5]] != 0):
                raise DesignError("a tracked plan can only be shifted in cart position or angle")
        else:
            ref = np.zeros(6) if x_ref is None else check.state("x_ref", x_ref)
            self._shift = np.zeros(6)
        self._x_ref = np.array(ref, dtype=float)
        self._x_ref.setflags(write=False)
        self._p = np.array(self.params.as_tuple(), dtype=float)
        self._ref_table: tuple[np.ndarray, np.ndarray] | None = None
        if plan is not None:
            n = math.ceil(plan.T / self._Ts) + self.horizon + 2
            tt = np.arange(n) * self._Ts
            self._ref_table = (plan.state_at(tt) + self._shift, np.asarray(plan.force_at(tt), float))
        self.reset()

    # ------------------------------------------------------------------ contract

    @property
    def sample_time(self) -> float:
        """Controller period Ts (s)."""
        return self._Ts

    @property
    def x_ref(self) -> np.ndarray:
        """(6,) the set-point (with a plan: where it ends)."""
        return self._x_ref

    @property
    def u_eq(self) -> float:
        return 0.0

    @property
    def estimator(self) -> None:
        return None

    @property
    def weights(self) -> tuple[np.ndarray, float]:
        return self.Q, self.R

    def with_setpoint(self, x_ref: Any) -> NMPC:
        """The same design (fresh warm start and statistics) driving to another set-point (6,)."""
        target = check.state("x_ref", x_ref)
        if np.array_equal(target, self._x_ref):
            return self
        return NMPC(
            self.params,
            self.horizon,
            self._Ts,
            self.Q,
            self.R,
            self.P,
            self.u_max,
            self.x_max,
            self.x_margin,
            self.plan,
            target,
            self.substeps,
            self.solver,
            self.max_iter,
            self.max_iter_cold,
            self.tol,
            self.rho1,
            self.rho2,
            self.jit,
            self.name,
        )

    def closed_loop_poles(self, model: LinearModel) -> np.ndarray:
        """The z-plane poles of the DLQR it equals near upright with no constraint active."""
        return self.lqr.poles

    def linear_law(self) -> None:
        """None: the force comes from an optimisation at every sample."""
        return None

    def describe(self) -> dict[str, Any]:
        """JSON-ready description: design, solver and the statistics of the last run."""
        out: dict[str, Any] = {
            "type": "nmpc",
            "name": self.name,
            "sample_time": self._Ts,
            "horizon": self.horizon,
            "substeps": self.substeps,
            "solver": self.solver,
            "max_iter": self.max_iter,
            "max_iter_cold": self.max_iter_cold,
            "tol": self.tol,
            "Q": self.Q.tolist(),
            "R": self.R,
            "P": self.P.tolist(),
            "u_max": self.u_max,
            "x_max": self.x_max,
            "x_margin": self.x_margin,
            "rho1": self.rho1,
            "rho2": self.rho2,
            "jit": self.jit,
            "compiled": self.solver in QP_SOLVERS
            and self.jit
            and _functions(self.horizon, self.substeps, self._Ts, True)["jit"],
            "x_ref": self._x_ref.tolist(),
            "tracks_plan": self.plan is not None,
        }
        if self.stats.t:
            out["solve_stats"] = self.statistics().to_dict()
            out["solve_times"] = {"t": list(self.stats.t), "seconds": list(self.stats.seconds)}
        return out

    @property
    def predicted(self) -> tuple[np.ndarray, np.ndarray]:
        """The last solution: predicted states (N + 1, 6) and forces (N,) (N), from the last call."""
        return self._X.copy(), self._U.copy()

    # ------------------------------------------------------------------ statistics

    def reset(self) -> None:
        """Forget the warm start and the statistics (done at every new run's first call)."""
        N = self.horizon
        self.stats = StepRecord()
        self._t_last: float | None = None
        self._X = np.zeros((N + 1, 6))
        self._U = np.zeros(N)
        self._valid = 0  # how many of the stored forces are still ahead (shifted solution)
        self._nlp_lam: tuple[np.ndarray, np.ndarray] | None = None
        self._qp: Any = None  # the QP solver of this run, built at its first solve

    def statistics(self) -> SolveStatistics:
        """Summary of the current run's per-step records."""
        s = self.stats
        ms = np.array(s.seconds) * 1e3
        statuses: dict[str, int] = {}
        for st in s.status:
            statuses[st] = statuses.get(st, 0) + 1
        sqp = np.array(s.sqp_iterations, dtype=float)
        qp = np.array(s.qp_iterations, dtype=float)
        return SolveStatistics(
            solver=self.solver,
            steps=len(ms),
            sample_time_ms=self._Ts * 1e3,
            median_ms=_pct(ms, 50),
            p95_ms=_pct(ms, 95),
            max_ms=float(ms.max()) if ms.size else math.nan,
            over_period=int(np.sum(ms > self._Ts * 1e3)),
            fallbacks=sum(1 for f in s.fallback if f),
            statuses=statuses,
            mean_sqp_iterations=float(sqp.mean()) if sqp.size else math.nan,
            max_sqp_iterations=int(sqp.max()) if sqp.size else 0,
            mean_qp_iterations=float(qp.mean()) if qp.size else math.nan,
        )

    # ------------------------------------------------------------------ reference

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(N + 1, 6) reference states and (N,) reference forces (N) at ``t + k Ts``."""
        N = self.horizon
        if self._ref_table is None:
            return np.tile(self._x_ref, (N + 1, 1)), np.zeros(N)
        j = t / self._Ts
        jr = round(j)
        xs, us = self._ref_table
        if abs(j - jr) < 1e-9 and jr >= 0:
            idx = np.minimum(jr + np.arange(N + 1), len(us) - 1)
            return xs[idx], us[idx[:-1]]
        assert self.plan is not None
        tt = t + np.arange(N + 1) * self._Ts
        return self.plan.state_at(tt) + self._shift, np.asarray(self.plan.force_at(tt[:-1]), float)

    # ------------------------------------------------------------------ the control law

    def __call__(self, t: float, x: np.ndarray) -> float:
        """Force (N) at time t (s) for the measured state x (6,); see the module docstring."""
        x = np.asarray(x, dtype=float)
        if x.shape != (6,):
            raise ConfigError("the NMPC is not vectorised: call it with one state (6,)")
        clock = time.perf_counter()
        cold = self._t_last is None or t <= self._t_last
        if cold:
            self.reset()
        else:
            self._shift_solution(max(1, round((t - self._t_last) / self._Ts)))
        self._t_last = float(t)
        Xr, Ur = self.reference(t)
        if cold:
            self._cold_guess(x, Xr, Ur)
        iters = self.max_iter_cold if cold else self.max_iter
        fallback = ""
        sqp_it = qp_it = 0
        try:
            # one BLAS thread: on a busy machine a threaded GEMM of the condensing stalls (10x)
            with one_blas_thread(), np.errstate(all="ignore"):
                if self.solver in QP_SOLVERS:
                    ok, status, sqp_it, qp_it = self._sqp(x, Xr, Ur, iters)
                else:
                    ok, status, sqp_it, qp_it = self._nlp(x, Xr, Ur, iters)
        except RuntimeError as exc:  # a CasADi solver error: never raised to the loop
            ok, status = False, f"error: {str(exc).splitlines()[0][:80]}"
        if ok and np.all(np.isfinite(self._U)):
            self._valid = self.horizon
            u = float(self._U[0])
        elif self._valid > 0 and not cold:
            fallback = "shifted"
            u = float(self._U[0])
        else:
            fallback = "lqr"
            u = float(self.lqr(t, x - self._x_ref + self.lqr.x_ref))
            self._valid = 0
        if self.u_max is not None:
            u = min(max(u, -self.u_max), self.u_max)
        s = self.stats
        s.t.append(float(t))
        s.sqp_iterations.append(int(sqp_it))
        s.qp_iterations.append(int(qp_it))
        s.status.append(status)
        s.fallback.append(fallback)
        s.seconds.append(time.perf_counter() - clock)
        return u

    def _shift_solution(self, steps: int) -> None:
        """Advance the stored solution by ``steps`` samples (last force and state repeated)."""
        N = self.horizon
        steps = min(steps, N)
        self._U = np.concatenate([self._U[steps:], np.repeat(self._U[-1:], steps)])
        self._X = np.concatenate([self._X[steps:], np.repeat(self._X[-1:], steps, axis=0)])
        self._valid = max(0, self._valid - steps)

    def _cold_guess(self, x: np.ndarray, Xr: np.ndarray, Ur: np.ndarray) -> None:
        """Initial guess at a cold start: the plan (tracking) or the LQR closed loop (balancing)."""
        if self.plan is not None:
            self._X, self._U = Xr.copy(), Ur.copy()
            self._X[0] = x
            return
        X, U = _functions(self.horizon, self.substeps, self._Ts, self.jit)["lqr_rollout"](
            x, self._p, self.lqr.K[0], self._x_ref, self.u_max if self.u_max is not None else 1e9
        )
        self._X, self._U = np.array(X).T, np.array(U).ravel()

    # ------------------------------------------------------------------ condensed GN-SQP

    def _sqp(self, x: np.ndarray, Xr: np.ndarray, Ur: np.ndarray, iters: int) -> tuple[bool, str, int, int]:
        """Gauss-Newton SQP on the condensed QP (``iters`` iterations at most)."""
        N = self.horizon
        lin_map = _functions(N, self.substeps, self._Ts, self.jit)["lin_map"]
        track = self.x_max is not None
        if self._qp is None:
            self._qp = _qp_solver(N, self.solver, track)
        qp = self._qp
        umax = self.u_max if self.u_max is not None else np.inf
        xlim = (self.x_max - self.x_margin) if track else 0.0
        W = np.concatenate([np.broadcast_to(self.Q, (N - 1, 6, 6)), self.P[None]])
        qp_total, status, it = 0, "not run", 0
        for it in range(1, iters + 1):
            Fm, Am, Bm = lin_map(self._X[:-1].T, self._U[None], self._p, self._Ts)
            F = np.asarray(Fm).T
            A = np.asarray(Am).reshape(6, N, 6).transpose(1, 0, 2)
            B = np.asarray(Bm).T
            G, c = condense(x, self._X, self._U, F, A, B)
            G1, e = G[1:], self._X[1:] + c[1:] - Xr[1:]  # nodes 1..N
            WG = W @ G1  # (N, 6, N)
            H = np.zeros((N + 1, N + 1))
            H[:N, :N] = 2 * (self.R * np.eye(N) + G1.reshape(6 * N, N).T @ WG.reshape(6 * N, N))
            H[N, N] = 2 * self.rho2
            g = np.append(2 * (self.R * (self._U - Ur) + np.einsum("kin,ki->n", WG, e)), self.rho1)
            args = {
                "h": H,
                "g": g,
                "lbx": np.append(-umax - self._U, 0.0),
                "ubx": np.append(umax - self._U, np.inf),
            }
            if track:
                # x_k + s >= -xlim and x_k - s <= xlim at nodes 1..N (one slack s >= 0)
                Gx, xnom, one = G1[:, 0, :], self._X[1:, 0] + c[1:, 0], np.ones((N, 1))
                args.update(
                    a=np.block([[Gx, one], [Gx, -one]]),
                    lba=np.concatenate([-xlim - xnom, np.full(N, -np.inf)]),
                    uba=np.concatenate([np.full(N, np.inf), xlim - xnom]),
                )
            sol = qp(**args)
            st = qp.stats()
            qp_total += int(st.get("iter_count", st.get("n_iter", 0)) or 0)
            status = str(st.get("return_status", "unknown"))
            du = np.asarray(sol["x"]).ravel()[:N]
            if not st.get("success", False):
                return False, status, it, qp_total
            if not np.all(np.isfinite(du)):
                return False, "non-finite step", it, qp_total
            self._U = self._U + du
            self._X = self._X + c + G @ du
            if np.abs(du).max() < self.tol:
                break
        return True, status, it, qp_total

    def _nlp(self, x: np.ndarray, Xr: np.ndarray, Ur: np.ndarray, iters: int) -> tuple[bool, str, int, int]:
        N = self.horizon
        track = self.x_max is not None
        solver = _nlp_solver(N, self.substeps, self._Ts, self.solver, iters, track)
        umax = self.u_max if self.u_max is not None else np.inf
        xlim = (self.x_max - self.x_margin) if track else 0.0
        nw = 8 * N + 6
        lbw, ubw = np.full(nw, -np.inf), np.full(nw, np.inf)
        iu, isl = 8 * np.arange(N) + 6, 8 * np.arange(N) + 7
        lbw[iu], ubw[iu], lbw[isl] = -umax, umax, 0.0
        w0 = np.zeros(nw)
        for k in range(N + 1):
            w0[8 * k : 8 * k + 6] = self._X[k]
        w0[:6] = x
        w0[iu] = self._U
        pvec = np.concatenate(
            [
                x,
                Xr.ravel(),
                Ur,
                self._p,
                self.Q.ravel(order="F"),
                [self.R],
                self.P.ravel(order="F"),
                [xlim, self.rho1, self.rho2],
            ]
        )
        ng = 6 * (N + 1) + (2 * N if track else 0)
        lbg, ubg = np.zeros(ng), np.zeros(ng)
        if track:
            rows = (6 + 8 * np.arange(N))[:, None] + np.array([0, 1])  # before each stage's defect
            lbg[rows.ravel()] = -np.inf
        args = {"x0": w0, "p": pvec, "lbx": lbw, "ubx": ubw, "lbg": lbg, "ubg": ubg}
        if self._nlp_lam is not None and self._valid > 0:
            args["lam_x0"], args["lam_g0"] = self._nlp_lam
        sol = solver(**args)
        st = solver.stats()
        status = str(st.get("return_status", "unknown"))
        it = int(st.get("iter_count", 0) or 0)
        w = np.array(sol["x"]).ravel()
        # an iteration limit is the real-time scheme's budget, not a failure
        ok = bool(st.get("success", False)) or ("max" in status.lower() and "iter" in status.lower())
        if not ok or not np.all(np.isfinite(w)):
            return False, status, it, 0
        self._X = np.array([w[8 * k : 8 * k + 6] for k in range(N + 1)])
        self._U = w[iu]
        self._nlp_lam = (np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel())
        return True, status, it, 0


# ---------------------------------------------------------------------- CasADi builders


def _rk4(f: Any, x: Any, u: Any, p: Any, h: Any, substeps: int) -> Any:
    """``substeps`` classical RK4 steps of dx/dt = f(x, u, p) over h (s) each (CasADi)."""
    for _ in range(substeps):
        k1 = f(x, u, p)
        k2 = f(x + h / 2 * k1, u, p)
        k3 = f(x + h / 2 * k2, u, p)
        k4 = f(x + h * k3, u, p)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@functools.lru_cache(maxsize=16)
def _stage_functions(substeps: int, jit: bool = False) -> dict[str, Any]:
    """RK4 map Phi(x, u, p, Ts) and its Jacobians (SX Functions, cached).

    With ``jit`` the linearisation is compiled to machine code by the system's C compiler (once
    per process, about 1 s; 9x faster than CasADi's virtual machine: 0.12 ms instead of 1.1 ms
    for 25 nodes). ``"jit"`` in the result says whether that worked; without a compiler the
    virtual machine serves.
    """
    import casadi as ca

    from dipcontrol.model.casadi_model import N_PARAMS, dynamics_function

    f = dynamics_function()
    x, u = ca.SX.sym("x", 6), ca.SX.sym("u")
    p, Ts = ca.SX.sym("p", N_PARAMS), ca.SX.sym("Ts")
    xn = _rk4(f, x, u, p, Ts / substeps, substeps)
    phi = ca.Function("dip_rk4", [x, u, p, Ts], [xn])
    outputs = [xn, ca.jacobian(xn, x), ca.jacobian(xn, u)]
    lin = ca.Function("dip_rk4_lin", [x, u, p, Ts], outputs)
    compiled = False
    if jit:
        try:
            lin = ca.Function(
                "dip_rk4_lin_jit",
                [x, u, p, Ts],
                outputs,
                {
                    "jit": True,
                    "compiler": "shell",
                    "jit_cleanup": True,
                    "jit_options": {"flags": ["-O1"], "verbose": False},
                },
            )
            compiled = True
        except RuntimeError:  # no working C compiler: the virtual machine
            pass
    return {"phi": phi, "lin": lin, "jit": compiled}


@functools.lru_cache(maxsize=16)
def _functions(N: int, substeps: int, Ts: float, jit: bool = False) -> dict[str, Any]:
    """CasADi Functions of horizon N at period Ts (built once, cached).

    ``lin_map(X (6, N), U (1, N), p, Ts) -> (F (6, N), A (6, 6 N), B (6, N))``: ``Phi`` and its
    Jacobians at every node, in one call; ``lqr_rollout(x0, p, K, x_ref, u_max) -> (X (6, N + 1),
    U (N,))``: the clipped discrete-LQR closed loop on the prediction model (the cold-start guess).
    """
    import casadi as ca

    from dipcontrol.model.casadi_model import N_PARAMS

    st = _stage_functions(substeps, jit)
    lin_map = st["lin"].map("nmpc_lin_map", "serial", N, [2, 3], [])
    x0, p = ca.SX.sym("x0", 6), ca.SX.sym("p", N_PARAMS)
    K, xr, umax = ca.SX.sym("K", 6), ca.SX.sym("xr", 6), ca.SX.sym("umax")
    xs, us = [x0], []
    for _ in range(N):
        uk = ca.fmin(ca.fmax(-ca.dot(K, xs[-1] - xr), -umax), umax)
        us.append(uk)
        xs.append(st["phi"](xs[-1], uk, p, Ts))
    rollout = ca.Function("nmpc_lqr_rollout", [x0, p, K, xr, umax], [ca.horzcat(*xs), ca.vertcat(*us)])
    return {"lin_map": lin_map, "lqr_rollout": rollout, "jit": st["jit"]}


def condense(
    x0: np.ndarray, Xb: np.ndarray, Ub: np.ndarray, F: np.ndarray, A: np.ndarray, B: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Condensing of the multiple-shooting linearisation: ``dX_k = c_k + G_k du``.

    ``dx_0 = x0 - Xb_0``, ``dx_{k+1} = A_k dx_k + B_k du_k + d_k`` with the defect
    ``d_k = F_k - Xb_{k+1}``; ``Xb`` (N + 1, 6), ``Ub`` (N,), ``F`` (N, 6), ``A`` (N, 6, 6),
    ``B`` (N, 6). Returns ``G`` (N + 1, 6, N) and ``c`` (N + 1, 6).
    """
    N = Ub.size
    G = np.zeros((N + 1, 6, N))
    c = np.empty((N + 1, 6))
    c[0] = x0 - Xb[0]
    for k in range(N):
        G[k + 1] = A[k] @ G[k]
        G[k + 1, :, k] += B[k]
        c[k + 1] = A[k] @ c[k] + F[k] - Xb[k + 1]
    return G, c


def _qp_solver(N: int, plugin: str, track: bool) -> Any:
    """A conic solver of the condensed QP (dense H (N+1)^2, 2N track rows).

    Built per run (:meth:`NMPC.reset`, a few ms): an active-set solver keeps its last active set
    in its memory, so a shared instance would make a run depend on the runs before it.
    """
    import casadi as ca

    H = ca.Sparsity.dense(N + 1, N + 1)
    A = ca.Sparsity.dense(2 * N, N + 1) if track else ca.Sparsity(0, N + 1)
    opts: dict[str, Any] = {"error_on_fail": False}
    if plugin == "qpoases":
        opts.update(printLevel="none", sparse=False)
    elif plugin == "qrqp":
        opts.update(print_iter=False, print_header=False, print_info=False)
    elif plugin == "osqp":
        opts.update(
            osqp={"verbose": False, "eps_abs": 1e-8, "eps_rel": 1e-8, "polish": True, "max_iter": 4000},
            warm_start_primal=True,
        )
    return ca.conic("nmpc_qp", plugin, {"h": H, "a": A}, opts)


@functools.lru_cache(maxsize=16)
def _nlp_solver(N: int, substeps: int, Ts: float, plugin: str, max_iter: int, track: bool) -> Any:
    """nlpsol on the multiple-shooting NLP, stage-ordered for fatrop's structure detection.

    ``w = [x_0, u_0, s_0, x_1, u_1, s_1, ..., x_N]`` (8 per stage, 6 at the end); the track
    slack is one per node ``k = 0..N-1`` (a stage's constraint may only use its own variables;
    the QP path's one slack covers nodes 1..N). Parameters
    ``[x0 (6), Xr (6 (N+1)), Ur (N), p (13), Q (36), R, P (36), xlim, rho1, rho2]``.
    """
    import casadi as ca

    from dipcontrol.model.casadi_model import N_PARAMS

    phi = _stage_functions(substeps)["phi"]
    w = ca.SX.sym("w", 8 * N + 6)
    npar = 6 + 6 * (N + 1) + N + N_PARAMS + 36 + 1 + 36 + 3
    par = ca.SX.sym("par", npar)
    sizes = [6, 6 * (N + 1), N, N_PARAMS, 36, 1, 36, 1, 1, 1]
    parts, o = [], 0
    for n in sizes:
        parts.append(par[o : o + n])
        o += n
    x0, Xr, Ur, p, Qv, R, Pv, xlim, rho1, rho2 = parts
    Q, P = ca.reshape(Qv, 6, 6), ca.reshape(Pv, 6, 6)
    X = [w[8 * k : 8 * k + 6] for k in range(N + 1)]
    U = [w[8 * k + 6] for k in range(N)]
    S = [w[8 * k + 7] for k in range(N)]
    J = 0
    g, eq = [X[0] - x0], [True] * 6
    for k in range(N):
        e = X[k] - Xr[6 * k : 6 * k + 6]
        J += ca.bilin(Q, e, e) + R * (U[k] - Ur[k]) ** 2 + rho1 * S[k] + rho2 * S[k] ** 2
        if track:
            g.append(ca.vertcat(-X[k][0] - S[k] - xlim, X[k][0] - S[k] - xlim))
            eq += [False, False]
        g.append(X[k + 1] - phi(X[k], U[k], p, Ts))
        eq += [True] * 6
    eN = X[N] - Xr[6 * N :]
    J += ca.bilin(P, eN, eN)
    nlp = {"x": w, "p": par, "f": J, "g": ca.vertcat(*g)}
    opts: dict[str, Any] = {"print_time": False, "error_on_fail": False}
    if plugin == "ipopt":
        opts.update(
            {
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "ipopt.max_iter": max_iter,
                "ipopt.warm_start_init_point": "yes",
                "ipopt.tol": 1e-6,
                "ipopt.linear_solver": "mumps",
            }
        )
    elif plugin == "sqpmethod":
        opts.update(
            {
                "qpsol": "qrqp",
                "max_iter": max_iter,
                "print_header": False,
                "print_iteration": False,
                "print_status": False,
                "qpsol_options": {
                    "print_iter": False,
                    "print_header": False,
                    "print_info": False,
                    "error_on_fail": False,
                },
                "hessian_approximation": "exact",
                "convexify_strategy": "regularize",
            }
        )
    else:  # fatrop
        opts.update(
            {
                "structure_detection": "auto",
                "equality": eq,
                "fatrop": {"print_level": 0, "max_iter": max_iter, "tol": 1e-6},
            }
        )
    return ca.nlpsol("nmpc_nlp", plugin, nlp, opts)
