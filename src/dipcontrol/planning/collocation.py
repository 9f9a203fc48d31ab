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

from dipcontrol.model.params import Params

STATE_SCALE = np.array([0.5, 3.0, np.pi, 15.0, np.pi, 20.0])
"""Typical magnitudes of [x, xdot, theta1, theta1dot, theta2, theta2dot] (m, m/s, rad, rad/s):
the decision variables and the defects are divided by them."""
MAX_INTERVALS = 400
"""Largest number of intervals a plan may have (the NLP grows as 24 N variables)."""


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


def initial_guess(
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
    v = np.array([1, ratio, 1, ratio, 1, ratio], dtype=float)
    return plan_x * v, plan_xm * v, plan_u * ratio**2, plan_um * ratio**2


@dataclass
class CollocationSolve:
    """One IPOPT solve at a fixed T.

    ``ok`` converged and feasible (constraint violation at most 10 tol); ``status`` IPOPT's return
    status; ``iterations``; ``objective`` the effort int (u / u_max)^2 dt (s); ``parts`` the
    solution ``(x (N + 1, 6), x_mid (N, 6), u (N + 1,), u_mid (N,))`` in SI units.
    """

    ok: bool
    status: str
    iterations: int
    objective: float
    parts: tuple[np.ndarray, ...] = field(default_factory=tuple)


@dataclass(frozen=True)
class CollocationProblem:
    """What every solve of one request shares (SI units).

    ``params`` the plant; ``x0`` (6,) the start; ``N`` intervals; ``u_lim`` the force bound the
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


def solve_collocation(
    req: CollocationProblem, xg: np.ndarray, T: float, guess: tuple[np.ndarray, ...]
) -> CollocationSolve:
    """Solve the transfer of ``req`` to rest at ``xg`` (6,) in ``T`` s from ``guess`` (as ``parts``)."""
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
    return CollocationSolve(
        ok, status, int(st.get("iter_count", -1)), float(sol["f"]), _unpack(w, req.N, req.u_scale)
    )
