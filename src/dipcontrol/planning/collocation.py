"""The direct-collocation transcription of a transfer at a fixed duration T (Hermite-Simpson).

:func:`solve_collocation` solves one :class:`CollocationProblem` at one ``T`` from one initial
guess (:func:`initial_guess`, or a solution at another T by :func:`resample`) with IPOPT, and
returns a :class:`CollocationSolve`. The NLP, its scaling and its margins are described in
``docs/design/planning.md``. CasADi is imported in the solver builder.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dipcontrol.interrupts import raise_pending
from dipcontrol.model.chain import CartPendulum
from dipcontrol.model.params import Params
from dipcontrol.model.plant import plant_for

STATE_SCALE = np.array([0.5, 3.0, np.pi, 15.0, np.pi, 20.0])
"""Typical magnitudes of [x, xdot, theta1, theta1dot, theta2, theta2dot] (m, m/s, rad, rad/s) of
the double: the decision variables and the defects are divided by them (:func:`state_scale`)."""
MAX_INTERVALS = 400
"""Largest number of intervals a plan may have (the NLP grows as (4 n_links + 6) N variables)."""


def state_scale(n_links: int = 2) -> np.ndarray:
    """Typical magnitudes (2N+2,) of the state of a chain of ``n_links`` links.

    The cart 0.5 m, 3 m/s; every angle pi; the first link's rate 15 rad/s, the others' 20 rad/s
    (:data:`STATE_SCALE` for the double).
    """
    rates = [15.0] + [20.0] * (n_links - 1)
    return np.array([0.5, 3.0, *(v for w in rates for v in (np.pi, w))])


@functools.lru_cache(maxsize=8)
def _collocation_solver(N: int, tol: float, max_iter: int, n_links: int = 2, free_T: bool = False) -> Any:
    """IPOPT on the scaled Hermite-Simpson NLP with N intervals (built once per N, cached).

    Decision vector w = [X (n, N+1), XM (n, N), U (N+1), UM (N)], all scaled, n = 2 n_links + 2.
    Parameters P = [params (5 n_links + 3), x0 (n), x_goal (n), T, u_scale]. With ``free_T`` the
    duration is a variable too, ``w[-1] = T / P_T``, and the objective is
    ``T / P_T + MIN_TIME_EFFORT * effort`` (minimum time, the effort a small regularisation).
    """
    import casadi as ca

    from dipcontrol.model.casadi_model import dynamics_function, n_params

    f = dynamics_function(n_links)
    n_p = n_params(n_links)
    nx = 2 * n_links + 2
    n_w = nx * (2 * N + 1) + 2 * N + 1
    w = ca.SX.sym("w", n_w + int(free_T))
    P = ca.SX.sym("P", n_p + 2 * nx + 2)
    p, x0, xg = P[:n_p], P[n_p : n_p + nx], P[n_p + nx : n_p + 2 * nx]
    T, u_scale = P[n_p + 2 * nx], P[n_p + 2 * nx + 1]
    if free_T:
        T = T * w[n_w]
    scale = ca.DM(state_scale(n_links))
    Z = ca.reshape(w[: nx * (N + 1)], nx, N + 1)
    ZM = ca.reshape(w[nx * (N + 1) : nx * (2 * N + 1)], nx, N)
    ZU = w[nx * (2 * N + 1) : nx * (2 * N + 1) + N + 1]
    ZUM = w[nx * (2 * N + 1) + N + 1 : n_w]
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
    objective = w[n_w] + MIN_TIME_EFFORT * effort if free_T else effort
    nlp = {"x": w, "p": P, "f": objective, "g": g}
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


MIN_TIME_EFFORT = 1e-3
"""Weight of the effort (s) beside the duration in the minimum-time objective (``T / T_ref``):
enough to make the bang-bang solution unique where it would chatter, small enough not to lengthen T."""


def _pack(x: np.ndarray, xm: np.ndarray, u: np.ndarray, um: np.ndarray, u_scale: float) -> np.ndarray:
    scale = state_scale(x.shape[1] // 2 - 1)
    return np.concatenate([(x / scale).ravel(), (xm / scale).ravel(), u / u_scale, um / u_scale])


def _unpack(w: np.ndarray, N: int, u_scale: float, n_links: int) -> tuple[np.ndarray, ...]:
    nx = 2 * n_links + 2
    scale = state_scale(n_links)
    n1 = nx * (N + 1)
    n2 = nx * (2 * N + 1)
    x = w[:n1].reshape(N + 1, nx) * scale
    xm = w[n1:n2].reshape(N, nx) * scale
    return x, xm, w[n2 : n2 + N + 1] * u_scale, w[n2 + N + 1 :] * u_scale


def _bounds(
    N: int, u_lim: float, u_scale: float, x_lim: float | None, xdot_max: float | None, n_links: int
) -> tuple[np.ndarray, np.ndarray]:
    nx = 2 * n_links + 2
    scale = state_scale(n_links)
    n = nx * (2 * N + 1)
    lb = np.full(n + 2 * N + 1, -np.inf)
    ub = np.full(n + 2 * N + 1, np.inf)
    states = np.arange(n).reshape(-1, nx)
    if x_lim is not None:
        lb[states[:, 0]], ub[states[:, 0]] = -x_lim / scale[0], x_lim / scale[0]
    if xdot_max is not None:
        lb[states[:, 1]], ub[states[:, 1]] = -xdot_max / scale[1], xdot_max / scale[1]
    lb[n:], ub[n:] = -u_lim / u_scale, u_lim / u_scale
    lb[n + N] = ub[n + N] = 0.0  # u_N = 0: the force of the upright rest, the LQR's u_eq
    return lb, ub


def initial_guess(
    x0: np.ndarray, xg: np.ndarray, T: float, N: int, rng: np.random.Generator | None, x_lim: float | None
) -> tuple[np.ndarray, ...]:
    """An initial guess on the knots and midpoints: a half-cosine blend, randomised unless rng is None."""
    tk = np.linspace(0.0, T, N + 1)
    tm = (tk[:-1] + tk[1:]) / 2
    nx = x0.size

    def states(t: np.ndarray, draws: np.ndarray | None) -> np.ndarray:
        s = t / T
        blend, dblend = (1 - np.cos(np.pi * s)) / 2, np.pi / (2 * T) * np.sin(np.pi * s)
        out = np.empty((t.size, nx))
        for i in range(0, nx, 2):
            out[:, i] = x0[i] + (xg[i] - x0[i]) * blend
            out[:, i + 1] = (xg[i] - x0[i]) * dblend
        if draws is not None:
            amp = draws[0] * (x_lim if x_lim is not None else 0.5)
            out[:, 0] += amp * np.sin(2 * np.pi * s) ** 2 * np.sign(np.sin(2 * np.pi * s))
            out[:, 0] = out[:, 0] if x_lim is None else np.clip(out[:, 0], -0.9 * x_lim, 0.9 * x_lim)
            for i, a in zip(range(2, nx, 2), draws[1:], strict=True):
                out[:, i] += a * np.sin(np.pi * s) ** 2
                out[:, i + 1] += a * np.pi / T * np.sin(2 * np.pi * s)
        return out

    def draws() -> np.ndarray | None:  # cart amplitude, then one detour per angle
        if rng is None:
            return None
        return np.array([rng.uniform(-0.6, 0.6), *(rng.uniform(-1.0, 1.0) for _ in range(nx // 2 - 1))])

    knots = states(tk, draws())
    return knots, states(tm, draws()), np.zeros(N + 1), np.zeros(N)


def resample(
    plan_x: np.ndarray,
    plan_xm: np.ndarray,
    plan_u: np.ndarray,
    plan_um: np.ndarray,
    T_new: float,
    T_old: float,
) -> tuple[np.ndarray, ...]:
    """A warm start for another T: the same grid in normalised time, velocities rescaled."""
    ratio = T_old / T_new
    v = np.tile([1.0, ratio], plan_x.shape[1] // 2)
    return plan_x * v, plan_xm * v, plan_u * ratio**2, plan_um * ratio**2


def _interval(T: float, N: int, tt: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Interval index k, local time s in [0, 1] and step h of times tt (s) on N intervals of [0, T]."""
    h = T / N
    tc = np.clip(np.asarray(tt, dtype=float), 0.0, T)
    k = np.minimum((tc / h).astype(int), N - 1)
    s = np.where(tc >= T, 1.0, (tc - k * h) / h)  # exactly the last knot from T on
    return k, s, h


def hermite_states(plant: CartPendulum, x: np.ndarray, u: np.ndarray, T: float, tt: np.ndarray) -> np.ndarray:
    """States (k, n) at times tt (k,) (s): the cubic Hermite interpolant of knots x (N + 1, n).

    On interval k the cubic through ``x_k``, ``x_{k+1}`` with slopes ``f(x_k, u_k)``,
    ``f(x_{k+1}, u_{k+1})`` of ``plant``; before 0 and after T the end states hold.
    """
    f = plant.dynamics(x, u)
    k, s, h = _interval(T, u.size - 1, tt)
    x0, x1, f0, f1 = x[k], x[k + 1], f[k] * h, f[k + 1] * h
    s = s[:, None]
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * x0 + h10 * f0 + h01 * x1 + h11 * f1


def quadratic_forces(u: np.ndarray, um: np.ndarray, T: float, tt: np.ndarray) -> np.ndarray:
    """Forces (k,) at times tt (k,) (s): the quadratic through u_k, u_m, u_{k+1} (Hermite-Simpson)."""
    N = u.size - 1
    k, s, _ = _interval(T, N, tt)
    u0, u_mid, u1 = u[k], um[np.minimum(k, N - 1)], u[k + 1]
    return u0 * (2 * s - 1) * (s - 1) + u_mid * 4 * s * (1 - s) + u1 * s * (2 * s - 1)


def interval_errors(
    params: Params, parts: tuple[np.ndarray, ...], T: float, rtol: float = 1e-12, atol: float = 1e-12
) -> np.ndarray:
    """(N, n) errors of a mesh: from each knot, the exact model under the plan's force.

    Row k is ``x(t_{k+1}) - x_{k+1}``, where ``x(t)`` is integrated from ``x_k`` over interval k
    by SciPy's DOP853 (tolerances ``rtol``, ``atol``) with the plan's own force (the quadratic of
    :func:`quadratic_forces`): what the discretisation leaves out, in state units (m, m/s, rad,
    rad/s). ``parts`` are ``(x, x_mid, u, u_mid)``; all intervals are integrated at once, as one
    stacked ODE in the local time s in [0, 1].
    """
    from scipy.integrate import solve_ivp

    x, _, u, um = parts
    plant = plant_for(params)
    N, n, h = u.size - 1, x.shape[1], T / (u.size - 1)
    u0, u1 = u[:-1], u[1:]

    def rhs(s: float, z: np.ndarray) -> np.ndarray:
        force = u0 * (2 * s - 1) * (s - 1) + um * 4 * s * (1 - s) + u1 * s * (2 * s - 1)
        return h * plant.dynamics(z.reshape(N, n), force).ravel()

    sol = solve_ivp(rhs, (0.0, 1.0), x[:-1].ravel(), method="DOP853", rtol=rtol, atol=atol)
    if not sol.success:
        return np.full((N, n), np.inf)
    return sol.y[:, -1].reshape(N, n) - x[1:]


def remesh(params: Params, parts: tuple[np.ndarray, ...], T: float, N_new: int) -> tuple[np.ndarray, ...]:
    """A warm start on ``N_new`` intervals: ``parts`` (x, x_mid, u, u_mid) of a plan of T s sampled
    at the new knots and midpoints through its own interpolants."""
    x, _, u, um = parts
    plant = plant_for(params)
    tk = np.linspace(0.0, T, N_new + 1)
    tm = (tk[:-1] + tk[1:]) / 2
    return (
        hermite_states(plant, x, u, T, tk),
        hermite_states(plant, x, u, T, tm),
        quadratic_forces(u, um, T, tk),
        quadratic_forces(u, um, T, tm),
    )


@dataclass
class CollocationSolve:
    """One IPOPT solve at a fixed T.

    ``ok`` converged and feasible (constraint violation at most 10 tol); ``status`` IPOPT's return
    status; ``iterations``; ``objective`` the effort int (u / u_max)^2 dt (s); ``parts`` the
    solution ``(x (N + 1, n), x_mid (N, n), u (N + 1,), u_mid (N,))`` (n = 2 n_links + 2) in SI units.
    """

    ok: bool
    status: str
    iterations: int
    objective: float
    parts: tuple[np.ndarray, ...] = field(default_factory=tuple)


@dataclass(frozen=True)
class CollocationProblem:
    """What every solve of one request shares (SI units).

    ``params`` the plant; ``x0`` (2N+2,) the start; ``N`` intervals; ``u_lim`` the force bound the
    plan keeps (N, margin taken off) and ``u_scale`` the force scale (the request's u_max);
    ``x_lim`` the track bound kept (m, margin taken off) or None; ``xdot_max`` a cart speed bound
    (m/s) or None; ``tol`` and ``max_iter`` IPOPT's tolerance and iteration limit.
    """

    params: Params
    x0: np.ndarray
    N: int
    u_lim: float
    u_scale: float
    x_lim: float | None
    xdot_max: float | None
    tol: float
    max_iter: int


def _checked_stats(solver: Any) -> dict[str, Any]:
    """The solver's stats after a solve, unless a signal came during it: IPOPT catches the
    exception of a Ctrl-C inside a solve and returns, so the signal guard of the process
    (:func:`dipcontrol.interrupts.raise_pending`) raises it here."""
    raise_pending()
    return solver.stats()


def solve_collocation(
    req: CollocationProblem, xg: np.ndarray, T: float, guess: tuple[np.ndarray, ...]
) -> CollocationSolve:
    """Solve the transfer of ``req`` to rest at ``xg`` (2N+2,) in ``T`` s from ``guess`` (as ``parts``)."""
    n_links = req.params.n_links
    solver = _collocation_solver(req.N, req.tol, req.max_iter, n_links)
    lbx, ubx = _bounds(req.N, req.u_lim, req.u_scale, req.x_lim, req.xdot_max, n_links)
    w0 = np.clip(_pack(*guess, req.u_scale), lbx, ubx)
    P = np.concatenate([req.params.as_tuple(), req.x0, xg, [T, req.u_scale]])
    sol = solver(x0=w0, p=P, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
    st = _checked_stats(solver)
    status = str(st.get("return_status", "unknown"))
    w = np.asarray(sol["x"], dtype=float).ravel()
    viol = float(np.abs(np.asarray(sol["g"], dtype=float)).max())
    ok = bool(st.get("success", False)) and viol <= 10 * req.tol and np.all(np.isfinite(w))
    return CollocationSolve(
        ok, status, int(st.get("iter_count", -1)), float(sol["f"]), _unpack(w, req.N, req.u_scale, n_links)
    )


def solve_min_time(
    req: CollocationProblem, xg: np.ndarray, T: float, guess: tuple[np.ndarray, ...], T_min: float
) -> tuple[CollocationSolve, float]:
    """The locally shortest transfer from a plan of ``T`` s (``guess``): T free in [T_min, T].

    Returns the solve (its ``objective`` is ``T_new / T`` plus the small effort term) and the
    duration found (s); the plan's ``parts`` are on the same N intervals of the new duration.
    """
    n_links = req.params.n_links
    solver = _collocation_solver(req.N, req.tol, req.max_iter, n_links, True)
    lbx, ubx = _bounds(req.N, req.u_lim, req.u_scale, req.x_lim, req.xdot_max, n_links)
    lbx, ubx = np.append(lbx, T_min / T), np.append(ubx, 1.0)
    w0 = np.clip(np.append(_pack(*guess, req.u_scale), 1.0), lbx, ubx)
    P = np.concatenate([req.params.as_tuple(), req.x0, xg, [T, req.u_scale]])
    sol = solver(x0=w0, p=P, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
    st = _checked_stats(solver)
    w = np.asarray(sol["x"], dtype=float).ravel()
    viol = float(np.abs(np.asarray(sol["g"], dtype=float)).max())
    ok = bool(st.get("success", False)) and viol <= 10 * req.tol and np.all(np.isfinite(w))
    parts = _unpack(w[:-1], req.N, req.u_scale, n_links)
    res = CollocationSolve(
        ok, str(st.get("return_status", "unknown")), int(st.get("iter_count", -1)), float(sol["f"]), parts
    )
    return res, float(w[-1] * T)
