"""Trajectory optimisation: swing-up (and any other transfer) plans by direct collocation.

A plan moves the plant from a start state ``x0`` to a state at rest at ``x_goal`` (default
upright at ``x = 0``) in a fixed time ``T`` under ``|u| <= u_max`` and ``|x| <= x_max``. It is
found by **Hermite-Simpson collocation** (separated form) on the exact nonlinear model: the
CasADi expressions of :mod:`dipcontrol.model.casadi_model`, generated from the same SymPy derivation
as the NumPy model the simulators run. On ``N`` intervals of ``h = T / N`` the decision
variables are the knot states ``x_k`` and forces ``u_k`` (k = 0..N) and the midpoint states and
forces ``x_m``, ``u_m`` (per interval), and the constraints are

    x_m = (x_k + x_{k+1}) / 2 + h / 8 (f_k - f_{k+1})          (Hermite interpolation)
    x_{k+1} - x_k = h / 6 (f_k + 4 f_m + f_{k+1})                (Simpson quadrature)

with ``f = f(x, u)``; the end ``x_N = x_goal`` and ``u_N = u_eq = 0`` (at rest upright the force
is 0, so that the tracking controller hands off to the balancing LQR without a jump in force).
The objective is the effort ``int (u / u_max)^2 dt`` (Simpson's rule): of all plans that fit
in ``T`` it keeps the force furthest from the limit, which leaves the feedback room.

**Scaling.** Every decision variable is divided by a typical magnitude (0.5 m, 3 m/s, pi rad,
15 rad/s, pi rad, 20 rad/s, ``u_max``) and every defect by the same state scale, so IPOPT sees
numbers of order 1 whatever the units.

**Margins.** The plan uses ``|u| <= u_max - u_margin`` and ``|x| <= x_max - x_margin`` at knots
and midpoints; the closed loop has the difference for its corrections (defaults: 10 % of the
force, 5 cm of the track).

**Windings.** Each angle may end at any multiple of ``2 pi``: from ``theta`` the candidates are
``2 pi floor(theta / 2 pi)`` and ``2 pi ceil(theta / 2 pi)`` (from down-down 0 and 2 pi for
each link, 4 combinations). Every combination is tried.

**Multi-start.** ``starts`` seeded initial guesses per winding: the first is a smooth
(half-cosine) blend of the angles from start to end with the cart at rest, the others add a
random cart excursion and random angle detours (``numpy.random.default_rng(seed)``). The best
converged plan (least effort) wins; the statistics count starts tried and converged.

**Continuation in T.** A short swing-up is a hard NLP from a naive guess (from down-down at
T = 2 s about 1 in 6 naive starts converge, at 3 s 5 in 6). So every start is first solved at an
easy horizon (``T_bounds[1]``, 3 s) and then continued down in steps of ``t_step`` to the
requested ``T``, each step warm-started from the last (the plan resampled in normalised time,
velocities and forces rescaled); a start counts as converged when it reaches ``T``.

**Shortest time.** With ``T=None`` each start is continued down until a step fails; the start
that got furthest is then bisected between its last feasible and first infeasible ``T`` until
the bracket is narrower than ``t_tol``.

**Mirror symmetry.** When the request is symmetric under ``x -> -x, theta -> -theta`` (start and
goal at x = 0 at rest, angles whole multiples of pi, goal upright), windings come in mirror
pairs with the same T and effort, and only one of each pair is solved.

CasADi is imported lazily (in the functions that build or run solvers).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from dipcontrol import validation as check
from dipcontrol.errors import DipcontrolError
from dipcontrol.model.params import Params
from dipcontrol.model.plant import EQUILIBRIA, DoublePendulumCart

if TYPE_CHECKING:
    from dipcontrol.control.time_varying import TimeVaryingFeedback
    from dipcontrol.sim.rig import RigEffects
    from dipcontrol.sim.trajectory import Trajectory

#: Typical magnitudes of [x, xdot, theta1, theta1dot, theta2, theta2dot] (m, m/s, rad, rad/s):
#: the decision variables and the defects are divided by them.
STATE_SCALE = np.array([0.5, 3.0, np.pi, 15.0, np.pi, 20.0])
#: Largest number of intervals a plan may have (the NLP grows as 24 N variables).
MAX_INTERVALS = 400


class PlanningError(DipcontrolError):
    """No plan satisfies the request (infeasible limits or time), or the request is bad."""


@dataclass(frozen=True)
class SolverStats:
    """What the optimiser did for a plan.

    Attributes
    ----------
    converged : the returned plan is a converged, feasible solution
    iterations : IPOPT iterations of the final solve
    solve_seconds : wall time of the whole search (all starts, all bisection steps), s
    starts_tried, starts_converged : initial guesses tried / converged in the multi-start
    solves : fixed-T solves in total (multi-start and bisection)
    solver : "ipopt"
    return_status : IPOPT's status of the final solve
    objective : effort int (u / u_max)^2 dt of the plan, s
    bisection : (T, feasible) of every bisection step, in order
    """

    converged: bool
    iterations: int
    solve_seconds: float
    starts_tried: int
    starts_converged: int
    solves: int
    solver: str
    return_status: str
    objective: float
    bisection: tuple[tuple[float, bool], ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {
            "converged": self.converged,
            "iterations": self.iterations,
            "solve_seconds": self.solve_seconds,
            "starts_tried": self.starts_tried,
            "starts_converged": self.starts_converged,
            "solves": self.solves,
            "solver": self.solver,
            "return_status": self.return_status,
            "objective": self.objective,
            "bisection": [list(b) for b in self.bisection],
        }


@dataclass(frozen=True, eq=False)
class Plan:
    """A collocated trajectory from ``x0`` to rest at ``x_goal`` (SI units, state order of the package).

    Attributes
    ----------
    params : the plant it was planned for
    t : (N + 1,) knot times, s, from 0 to T
    x : (N + 1, 6) knot states;  u : (N + 1,) knot forces, N
    x_mid : (N, 6) midpoint states;  u_mid : (N,) midpoint forces, N
    windings : (k1, k2) whole turns of the end angles (theta_i ends at x_goal + 2 pi k_i)
    u_max, x_max : the limits of the request (N, m); the plan keeps ``u_margin``, ``x_margin`` inside
    stats : :class:`SolverStats`
    """

    params: Params
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    x_mid: np.ndarray
    u_mid: np.ndarray
    windings: tuple[int, int]
    u_max: float
    x_max: float | None
    u_margin: float
    x_margin: float
    stats: SolverStats

    def __post_init__(self) -> None:
        for name in ("t", "x", "u", "x_mid", "u_mid"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def T(self) -> float:
        """Duration of the plan, s."""
        return float(self.t[-1])

    @property
    def N(self) -> int:
        """Number of collocation intervals."""
        return self.t.size - 1

    @property
    def x0(self) -> np.ndarray:
        return self.x[0]

    @property
    def x_goal(self) -> np.ndarray:
        """(6,) where the plan ends, windings included (the tracking controller's set-point)."""
        return self.x[-1]

    @property
    def max_abs_u(self) -> float:
        return float(max(np.abs(self.u).max(), np.abs(self.u_mid).max()))

    @property
    def max_abs_x(self) -> float:
        return float(max(np.abs(self.x[:, 0]).max(), np.abs(self.x_mid[:, 0]).max()))

    def defects(self) -> np.ndarray:
        """(N, 12) scaled collocation defects recomputed with the NumPy model (independent of CasADi).

        Columns 0-5: the Hermite midpoint condition, 6-11: Simpson's rule, each divided by
        :data:`STATE_SCALE`; zero for an exact solution of the collocation equations.
        """
        plant = DoublePendulumCart(self.params)
        h = self.T / self.N
        f = plant.dynamics(self.x, self.u)
        fm = plant.dynamics(self.x_mid, self.u_mid)
        hermite = self.x_mid - (self.x[:-1] + self.x[1:]) / 2 - h / 8 * (f[:-1] - f[1:])
        simpson = self.x[1:] - self.x[:-1] - h / 6 * (f[:-1] + 4 * fm + f[1:])
        return np.hstack([hermite, simpson]) / np.tile(STATE_SCALE, 2)

    def state_at(self, t: Any) -> np.ndarray:
        """States (6,) or (n, 6) at times t (s): the collocation's own cubic Hermite interpolant.

        On interval k, ``x(s)`` is the cubic through ``x_k``, ``x_{k+1}`` with slopes
        ``f_k``, ``f_{k+1}`` (which also passes through ``x_m``); before 0 and after T the end
        states hold.
        """
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        plant = DoublePendulumCart(self.params)
        f = plant.dynamics(self.x, self.u)
        k, s, h = self._interval(tt)
        x0, x1, f0, f1 = self.x[k], self.x[k + 1], f[k] * h, f[k + 1] * h
        s = s[:, None]
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        out = h00 * x0 + h10 * f0 + h01 * x1 + h11 * f1
        return out[0] if np.ndim(t) == 0 else out

    def force_at(self, t: Any) -> np.ndarray | float:
        """Forces (N) at times t (s): the quadratic through u_k, u_m, u_{k+1} (Hermite-Simpson)."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        k, s, _ = self._interval(tt)
        u0, um, u1 = self.u[k], self.u_mid[np.minimum(k, self.N - 1)], self.u[k + 1]
        out = u0 * (2 * s - 1) * (s - 1) + um * 4 * s * (1 - s) + u1 * s * (2 * s - 1)
        return float(out[0]) if np.ndim(t) == 0 else out

    def _interval(self, tt: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        h = self.T / self.N
        tc = np.clip(tt, 0.0, self.T)
        k = np.minimum((tc / h).astype(int), self.N - 1)
        s = np.where(tc >= self.T, 1.0, (tc - k * h) / h)  # exactly the last knot from T on
        return k, s, h

    def controller(
        self,
        Q: Any = None,
        R: Any = None,
        Qf: Any = None,
        dt: float = 0.005,
        sample_time: float | None = None,
        name: str = "swingup-tvlqr",
    ) -> TimeVaryingFeedback:
        """The tracking controller: TVLQR along the plan, handing off to the upright LQR at T.

        See :func:`dipcontrol.control.tvlqr.tvlqr` for ``Q``, ``R`` (defaults
        :data:`dipcontrol.control.tvlqr.DEFAULT_Q`, ``DEFAULT_R``), ``Qf`` (terminal weight of the
        balancing LQR, default Q) and ``dt`` (the table's knot spacing, s).
        """
        from dipcontrol.control.tvlqr import tvlqr

        return tvlqr(
            self.params,
            self.state_at,
            self.force_at,
            self.T,
            Q=Q,
            R=R,
            Qf=Qf,
            dt=dt,
            sample_time=sample_time,
            name=name,
        )

    def open_loop(self) -> Any:
        """The plan's force as an open-loop schedule (:class:`~dipcontrol.control.time_varying.OpenLoop`)."""
        from dipcontrol.control.time_varying import OpenLoop

        return OpenLoop(force=lambda t: float(self.force_at(t)), x_ref=self.x_goal, name="plan-open-loop")

    def simulate(
        self,
        t_final: float | None = None,
        params: Params | None = None,
        x0: Any = None,
        controller: Any = None,
        effects: RigEffects | None = None,
        **kwargs: Any,
    ) -> Trajectory:
        """Closed loop of :meth:`controller` (or ``controller``) on the nonlinear plant.

        ``t_final`` default ``T + 3`` s; ``params`` the simulated plant (default the plan's);
        ``x0`` default the plan's start; saturation at ``u_max`` and the track ``x_max`` of the
        request, no fall angle (the swing passes through the bottom). Other keywords go to
        :func:`dipcontrol.simulate`.
        """
        from dipcontrol.sim import simulate

        ctrl = controller if controller is not None else self.controller()
        plant = DoublePendulumCart(params if params is not None else self.params)
        options = {"u_max": self.u_max, "x_max": self.x_max, "fall_angle": None, **kwargs}
        return simulate(
            plant,
            ctrl,
            self.x0 if x0 is None else x0,
            self.T + 3.0 if t_final is None else t_final,
            effects=effects,
            **options,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the ``plan`` object of ``dipcontrol swingup --json``)."""
        return {
            "T": self.T,
            "max_abs_u": self.max_abs_u,
            "max_abs_x": self.max_abs_x,
            "solve_seconds": self.stats.solve_seconds,
            "converged": self.stats.converged,
            "starts": {"tried": self.stats.starts_tried, "converged": self.stats.starts_converged},
            "windings": list(self.windings),
            "N": self.N,
            "u_max": self.u_max,
            "x_max": self.x_max,
            "u_margin": self.u_margin,
            "x_margin": self.x_margin,
            "x0": self.x0.tolist(),
            "x_goal": self.x_goal.tolist(),
            "solver": self.stats.to_dict(),
        }


# ---------------------------------------------------------------------------- the NLP


@functools.lru_cache(maxsize=8)
def _collocation_solver(N: int, tol: float, max_iter: int) -> Any:
    """IPOPT on the scaled Hermite-Simpson NLP with N intervals (built once per N, cached).

    Decision vector w = [X (6, N+1), XM (6, N), U (N+1), UM (N)], all scaled. Parameters
    P = [params (13), x0 (6), x_goal (6), T, u_scale].
    """
    import casadi as ca

    from dipcontrol.model.casadi_model import N_PARAMS, dynamics_function

    f = dynamics_function()
    nx = 6
    w = ca.SX.sym("w", nx * (2 * N + 1) + 2 * N + 1)
    P = ca.SX.sym("P", N_PARAMS + 2 * nx + 2)
    p, x0, xg = P[:N_PARAMS], P[N_PARAMS : N_PARAMS + nx], P[N_PARAMS + nx : N_PARAMS + 2 * nx]
    T, u_scale = P[N_PARAMS + 2 * nx], P[N_PARAMS + 2 * nx + 1]
    scale = ca.DM(STATE_SCALE)
    Z = ca.reshape(w[: nx * (N + 1)], nx, N + 1)
    ZM = ca.reshape(w[nx * (N + 1) : nx * (2 * N + 1)], nx, N)
    ZU = w[nx * (2 * N + 1) : nx * (2 * N + 1) + N + 1]
    ZUM = w[nx * (2 * N + 1) + N + 1 :]
    X = ca.repmat(scale, 1, N + 1) * Z
    XM = ca.repmat(scale, 1, N) * ZM
    U, UM = u_scale * ZU.T, u_scale * ZUM.T
    fm = f.map(N + 1)
    F = fm(X, U, ca.repmat(p, 1, N + 1))
    FM = f.map(N)(XM, UM, ca.repmat(p, 1, N))
    h = T / N
    inv = ca.repmat(1 / scale, 1, N)
    hermite = (XM - (X[:, :-1] + X[:, 1:]) / 2 - h / 8 * (F[:, :-1] - F[:, 1:])) * inv
    simpson = (X[:, 1:] - X[:, :-1] - h / 6 * (F[:, :-1] + 4 * FM + F[:, 1:])) * inv
    g = ca.vertcat(ca.vec(hermite), ca.vec(simpson), (X[:, 0] - x0) / scale, (X[:, -1] - xg) / scale)
    effort = h / 6 * (ca.sumsqr(ZU[:-1]) + 4 * ca.sumsqr(ZUM) + ca.sumsqr(ZU[1:]))
    nlp = {"x": w, "p": P, "f": effort, "g": g}
    opts = {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.tol": tol,
        "ipopt.constr_viol_tol": tol,
        "ipopt.max_iter": max_iter,
        "ipopt.mu_strategy": "adaptive",
        "ipopt.linear_solver": "mumps",
    }
    return ca.nlpsol("dip_swingup", "ipopt", nlp, opts)


def _pack(x: np.ndarray, xm: np.ndarray, u: np.ndarray, um: np.ndarray, u_scale: float) -> np.ndarray:
    return np.concatenate([(x / STATE_SCALE).ravel(), (xm / STATE_SCALE).ravel(), u / u_scale, um / u_scale])


def _unpack(w: np.ndarray, N: int, u_scale: float) -> tuple[np.ndarray, ...]:
    n1 = 6 * (N + 1)
    n2 = 6 * (2 * N + 1)
    x = w[:n1].reshape(N + 1, 6) * STATE_SCALE
    xm = w[n1:n2].reshape(N, 6) * STATE_SCALE
    return x, xm, w[n2 : n2 + N + 1] * u_scale, w[n2 + N + 1 :] * u_scale


def _bounds(
    N: int, u_lim: float, u_scale: float, x_lim: float | None, xdot_max: float | None
) -> tuple[np.ndarray, np.ndarray]:
    n = 6 * (2 * N + 1)
    lb = np.full(n + 2 * N + 1, -np.inf)
    ub = np.full(n + 2 * N + 1, np.inf)
    states = np.arange(n).reshape(-1, 6)
    if x_lim is not None:
        lb[states[:, 0]], ub[states[:, 0]] = -x_lim / STATE_SCALE[0], x_lim / STATE_SCALE[0]
    if xdot_max is not None:
        lb[states[:, 1]], ub[states[:, 1]] = -xdot_max / STATE_SCALE[1], xdot_max / STATE_SCALE[1]
    lb[n:], ub[n:] = -u_lim / u_scale, u_lim / u_scale
    lb[n + N] = ub[n + N] = 0.0  # u_N = 0: the force of the upright rest, the LQR's u_eq
    return lb, ub


def _guess(
    x0: np.ndarray, xg: np.ndarray, T: float, N: int, rng: np.random.Generator | None, x_lim: float | None
) -> tuple[np.ndarray, ...]:
    """An initial guess on the knots and midpoints: a half-cosine blend, randomised unless rng is None."""
    tk = np.linspace(0.0, T, N + 1)
    tm = (tk[:-1] + tk[1:]) / 2

    def states(t: np.ndarray) -> np.ndarray:
        s = t / T
        blend, dblend = (1 - np.cos(np.pi * s)) / 2, np.pi / (2 * T) * np.sin(np.pi * s)
        out = np.empty((t.size, 6))
        for i in (0, 2, 4):
            out[:, i] = x0[i] + (xg[i] - x0[i]) * blend
            out[:, i + 1] = (xg[i] - x0[i]) * dblend
        if rng is not None:
            amp = rng.uniform(-0.6, 0.6) * (x_lim if x_lim is not None else 0.5)
            out[:, 0] += amp * np.sin(2 * np.pi * s) ** 2 * np.sign(np.sin(2 * np.pi * s))
            out[:, 0] = out[:, 0] if x_lim is None else np.clip(out[:, 0], -0.9 * x_lim, 0.9 * x_lim)
            for i, a in ((2, rng.uniform(-1.0, 1.0)), (4, rng.uniform(-1.0, 1.0))):
                out[:, i] += a * np.sin(np.pi * s) ** 2
                out[:, i + 1] += a * np.pi / T * np.sin(2 * np.pi * s)
        return out

    return states(tk), states(tm), np.zeros(N + 1), np.zeros(N)


def _resample(
    plan_x: np.ndarray,
    plan_xm: np.ndarray,
    plan_u: np.ndarray,
    plan_um: np.ndarray,
    T_new: float,
    T_old: float,
) -> tuple[np.ndarray, ...]:
    """A warm start for another T: the same grid in normalised time, velocities rescaled."""
    ratio = T_old / T_new
    v = np.array([1, ratio, 1, ratio, 1, ratio], dtype=float)
    return plan_x * v, plan_xm * v, plan_u * ratio**2, plan_um * ratio**2


@dataclass
class _Solve:
    ok: bool
    status: str
    iterations: int
    objective: float
    parts: tuple[np.ndarray, ...] = field(default_factory=tuple)


@dataclass(frozen=True)
class _Request:
    params: Params
    x0: np.ndarray
    N: int
    u_lim: float
    u_scale: float
    x_lim: float | None
    xdot_max: float | None
    tol: float
    max_iter: int


def _solve(req: _Request, xg: np.ndarray, T: float, guess: tuple[np.ndarray, ...]) -> _Solve:
    solver = _collocation_solver(req.N, req.tol, req.max_iter)
    lbx, ubx = _bounds(req.N, req.u_lim, req.u_scale, req.x_lim, req.xdot_max)
    w0 = np.clip(_pack(*guess, req.u_scale), lbx, ubx)
    P = np.concatenate([req.params.as_tuple(), req.x0, xg, [T, req.u_scale]])
    sol = solver(x0=w0, p=P, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
    st = solver.stats()
    status = str(st.get("return_status", "unknown"))
    w = np.asarray(sol["x"], dtype=float).ravel()
    viol = float(np.abs(np.asarray(sol["g"], dtype=float)).max())
    ok = bool(st.get("success", False)) and viol <= 10 * req.tol and np.all(np.isfinite(w))
    return _Solve(ok, status, int(st.get("iter_count", -1)), float(sol["f"]), _unpack(w, req.N, req.u_scale))


def winding_candidates(x0: np.ndarray, x_goal: np.ndarray) -> list[tuple[int, int]]:
    """Whole turns (k1, k2) to try: for each angle the multiples of 2 pi either side of its start."""
    options = []
    for i in (2, 4):
        d = (x0[i] - x_goal[i]) / (2 * np.pi)
        options.append(sorted({math.floor(d + 1e-9), math.ceil(d - 1e-9)}))
    return [(a, b) for a in options[0] for b in options[1]]


def _goal(x_goal: np.ndarray, windings: tuple[int, int]) -> np.ndarray:
    xg = x_goal.copy()
    xg[2] += 2 * np.pi * windings[0]
    xg[4] += 2 * np.pi * windings[1]
    return xg


def named_state(value: Any, what: str) -> np.ndarray:
    """A state (6,) from a named equilibrium (upright, down-down, up-down, down-up) or 6 numbers."""
    if isinstance(value, str):
        if value not in EQUILIBRIA:
            raise PlanningError(f"unknown {what} {value!r}; use one of {', '.join(EQUILIBRIA)} or 6 numbers")
        th1, th2 = EQUILIBRIA[value]
        return np.array([0.0, 0.0, th1, 0.0, th2, 0.0])
    return check.state(what, value)


def plan_swingup(
    params: Params | None = None,
    x0: Any = "down-down",
    x_goal: Any = "upright",
    u_max: float = 20.0,
    x_max: float | None = 0.5,
    T: float | None = None,
    N: int = 60,
    starts: int = 3,
    seed: int = 0,
    windings: tuple[int, int] | None = None,
    u_margin: float | None = None,
    x_margin: float | None = None,
    xdot_max: float | None = None,
    T_bounds: tuple[float, float] = (0.8, 3.0),
    t_step: float = 0.2,
    t_tol: float = 0.01,
    tol: float = 1e-8,
    max_iter: int = 300,
) -> Plan:
    """Plan a transfer of the plant from ``x0`` to rest at ``x_goal`` (see the module docstring).

    Parameters
    ----------
    params : the plant (default the habib-ayankoso preset)
    x0 : start state (6,) or equilibrium name (default "down-down")
    x_goal : end state at rest (6,) or name (default "upright"); velocities must be 0
    u_max : force limit, N;  x_max : track half-length, m (None: no track limit)
    T : plan duration, s; None: the shortest feasible (continuation, then bisection to ``t_tol``)
    T_bounds : (shortest T considered, the easy horizon every start is first solved at), s
    t_step : step of the continuation in T from the easy horizon down, s
    N : collocation intervals;  starts : initial guesses per winding;  seed : their seed
    windings : (k1, k2) to use only these whole turns (default: all candidates)
    u_margin : force kept for feedback, N (default 10 % of u_max)
    x_margin : track kept for feedback, m (default 0.05 m, at most a fifth of x_max)
    xdot_max : optional cart speed limit, m/s
    tol, max_iter : IPOPT tolerance (on the scaled constraints) and iteration limit

    Raises PlanningError (one line naming the limit) when no start converges.
    """
    params = params if params is not None else Params()
    x0v, xgv = named_state(x0, "start state x0"), named_state(x_goal, "goal state x_goal")
    if np.any(xgv[[1, 3, 5]] != 0):
        raise PlanningError("the goal state must be at rest (zero velocities)")
    u_max = check.positive("u_max", u_max, unit="N", error=PlanningError)
    x_max = check.positive("x_max", x_max, allow_none=True, unit="m", error=PlanningError)
    xdot_max = check.positive("xdot_max", xdot_max, allow_none=True, unit="m/s", error=PlanningError)
    N = check.count("N", N, minimum=4)
    if N > MAX_INTERVALS:
        raise PlanningError(f"N = {N} collocation intervals is more than the {MAX_INTERVALS} allowed")
    starts = check.count("starts", starts, minimum=1)
    u_margin = 0.1 * u_max if u_margin is None else float(u_margin)
    x_margin = (0.0 if x_max is None else min(0.05, 0.2 * x_max)) if x_margin is None else float(x_margin)
    if not 0 <= u_margin < u_max:
        raise PlanningError(f"u_margin must be in [0, u_max) = [0, {u_max:g}) N, got {u_margin:g}")
    if x_max is not None and not 0 <= x_margin < x_max:
        raise PlanningError(f"x_margin must be in [0, x_max) = [0, {x_max:g}) m, got {x_margin:g}")
    if x_max is not None and (abs(x0v[0]) > x_max or abs(xgv[0]) > x_max - x_margin):
        raise PlanningError(
            f"the start and goal cart positions must lie on the track |x| <= {x_max:g} m "
            f"(the goal within the margin, |x| <= {x_max - x_margin:g} m)"
        )
    req = _Request(
        params,
        x0v,
        N,
        u_max - u_margin,
        u_max,
        None if x_max is None else x_max - x_margin,
        xdot_max,
        float(tol),
        int(max_iter),
    )
    wind = [tuple(windings)] if windings is not None else winding_candidates(x0v, xgv)
    if windings is None and _mirror_symmetric(x0v, xgv):
        wind = _mirror_representatives(x0v, wind)
    T_lo, T_easy = (float(v) for v in T_bounds)
    if T is not None:
        T = check.positive("T", T, unit="s", error=PlanningError)
    rng = np.random.default_rng(check.count("seed", seed, error=PlanningError))
    clock = time.perf_counter()
    solves = 0

    def solve(xg: np.ndarray, T_try: float, guess: tuple[np.ndarray, ...]) -> _Solve:
        nonlocal solves
        solves += 1
        return _solve(req, xg, T_try, guess)

    # Each start: a solve at the easy horizon, then a continuation down in T (warm-started).
    target = T_lo if T is None else T
    found: list[tuple[float, float | None, _Solve, tuple[int, int]]] = []  # T, first failed T, plan, k
    tried = 0
    for k in wind:
        xg = _goal(xgv, k)
        for s in range(starts):
            tried += 1
            T_now = max(T_easy, target)
            res = solve(xg, T_now, _guess(x0v, xg, T_now, N, None if s == 0 else rng, req.x_lim))
            if not res.ok:
                continue
            failed = None
            while T_now > target + 1e-12:
                T_next = max(target, T_now - t_step)
                nxt = solve(xg, T_next, _resample(*res.parts, T_next, T_now))
                if not nxt.ok:
                    failed = T_next
                    break
                res, T_now = nxt, T_next
            if T is None or T_now <= T + 1e-12:
                found.append((T_now, failed, res, k))
    if not found:
        what = f"no plan of T = {T:g} s" if T is not None else f"no plan even at T = {T_easy:g} s"
        raise PlanningError(_infeasible(what, u_max, u_margin, x_max, x_margin, tried))
    bisection: list[tuple[float, bool]] = []
    if T is not None:
        T_plan, _, best, best_w = min(found, key=lambda c: c[2].objective)
    else:
        T_plan, hi_fail, best, best_w = min(found, key=lambda c: (round(c[0], 9), c[2].objective))
        lo = T_lo if hi_fail is None else hi_fail
        xg = _goal(xgv, best_w)
        while T_plan - lo > t_tol:
            mid = 0.5 * (lo + T_plan)
            res = solve(xg, mid, _resample(*best.parts, mid, T_plan))
            bisection.append((mid, res.ok))
            if res.ok:
                best, T_plan = res, mid
            else:
                lo = mid
    x, xm, u, um = best.parts
    stats = SolverStats(
        converged=best.ok,
        iterations=best.iterations,
        solve_seconds=time.perf_counter() - clock,
        starts_tried=tried,
        starts_converged=len(found),
        solves=solves,
        solver="ipopt",
        return_status=best.status,
        objective=best.objective,
        bisection=tuple(bisection),
    )
    return Plan(
        params=params,
        t=np.linspace(0.0, T_plan, N + 1),
        x=x,
        u=u,
        x_mid=xm,
        u_mid=um,
        windings=best_w,
        u_max=u_max,
        x_max=x_max,
        u_margin=u_margin,
        x_margin=x_margin,
        stats=stats,
    )


def _mirror_symmetric(x0: np.ndarray, x_goal: np.ndarray) -> bool:
    """Whether the mirror x -> -x, theta -> -theta maps the problem onto itself (up to whole turns)."""
    turns = x0[[2, 4]] / np.pi
    return bool(
        x0[0] == 0
        and x_goal[0] == 0
        and np.all(x0[[1, 3, 5]] == 0)
        and np.all(x_goal[[2, 4]] == 0)
        and np.allclose(turns, np.round(turns), atol=1e-12)
    )


def _mirror_representatives(x0: np.ndarray, wind: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """One winding of each mirror pair: the mirror of k from theta0 = m pi ends at 2 pi (m - k)."""
    m = np.round(x0[[2, 4]] / np.pi).astype(int)
    keep: list[tuple[int, int]] = []
    for k in wind:
        mirror = (int(m[0] - k[0]), int(m[1] - k[1]))
        if mirror not in keep:
            keep.append(k)
    return keep


def _infeasible(
    what: str, u_max: float, u_margin: float, x_max: float | None, x_margin: float, tried: int
) -> str:
    track = "no track limit" if x_max is None else f"|x| <= {x_max - x_margin:g} m (x_max {x_max:g} - margin)"
    return (
        f"{what} within |u| <= {u_max - u_margin:g} N (u_max {u_max:g} - margin) and {track}: "
        f"none of {tried} initial guesses converged; raise --u-max, --x-max or --T"
    )
