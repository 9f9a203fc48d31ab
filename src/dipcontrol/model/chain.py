"""The cart with a serial chain of N links in closed form (NumPy, vectorised over states).

State ``[x, xdot, theta1, theta1dot, ..., thetaN, thetaNdot]`` (m, m/s, rad, rad/s), angles
absolute from the upward vertical, positive towards +x; input ``u`` = horizontal force on the cart
(N). With ``mu_i = sum_{j>i} m_j`` (the mass beyond link i), ``h_i = m_i l_i + L_i mu_i`` (its
first moment about hinge i) and ``c_ik = L_i h_k`` for i < k, ``c_ii = J_i + m_i l_i^2 + L_i^2 mu_i``,
the Lagrangian gives ``M(q) qdd = F(q, qd, u)`` with

    M00 = M + sum m_i,   M0i = h_i cos th_i,   Mik = c_ik cos(th_i - th_k),
    F0 = u - b0 xd + sum_i h_i sin th_i thd_i^2,
    Fi = g h_i sin th_i - sum_k c_ik sin(th_i - th_k) thd_k^2 - (tau_i - tau_{i+1}),

where ``tau_i = b_i (thd_i - thd_{i-1})`` is the friction torque of joint i (``thd_0 = 0``,
``tau_{N+1} = 0``). :func:`dipcontrol.model.symbolic.derive` checks this for N = 1, 2, 3, 4.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from dipcontrol.errors import DipcontrolError
from dipcontrol.model.linear import LinearModel
from dipcontrol.model.params import Params


def equilibria(n_links: int) -> dict[str, tuple[float, ...]]:
    """Angles ``(theta1, ..., thetaN)`` (rad) of the 2^N equilibria, by name.

    Names join ``up``/``down`` per link from the cart (``"up-up-down"``), except that all links up
    is ``"upright"``; the order is upright, all down, then the others (for N = 2: upright,
    down-down, up-down, down-up).
    """
    words = list(itertools.product(("up", "down"), repeat=n_links))
    order = [words[0], words[-1], *words[1:-1]] if n_links > 1 else words
    table = {}
    for w in order:
        name = "upright" if all(s == "up" for s in w) else "-".join(w)
        table[name] = tuple(0.0 if s == "up" else np.pi for s in w)
    return table


def point_names(n_links: int) -> tuple[str, ...]:
    """Names of the drawn points: ``cart, com1, hinge2, com2, ..., hingeN, comN, tip``."""
    inner = [n for i in range(1, n_links + 1) for n in ((f"hinge{i}",) if i > 1 else ()) + (f"com{i}",)]
    return ("cart", *inner, "tip")


def state_names(n_links: int) -> tuple[str, ...]:
    """``x, xdot, theta1, theta1dot, ..., thetaN, thetaNdot``."""
    return ("x", "xdot", *(f"theta{i}{d}" for i in range(1, n_links + 1) for d in ("", "dot")))


@dataclass(frozen=True)
class Energy:
    """Kinetic, potential and total energy (J), each of the batch shape of the states."""

    kinetic: np.ndarray
    potential: np.ndarray

    @property
    def total(self) -> np.ndarray:
        return self.kinetic + self.potential


def check_states(x: np.ndarray | list, n_links: int) -> np.ndarray:
    """States as a float array of shape (2N+2,) or (k, 2N+2); DipcontrolError otherwise."""
    arr = np.asarray(x, dtype=float)
    n = 2 * n_links + 2
    if arr.shape[-1:] != (n,) or arr.ndim > 2:
        raise DipcontrolError(
            f"state must have shape ({n},) or (N, {n}) [{', '.join(state_names(n_links))}], got {arr.shape}"
        )
    return arr


def check_inputs(u: np.ndarray | float, x: np.ndarray) -> np.ndarray:
    """Forces as a float array: a scalar, or (k,) for states (k, n); DipcontrolError otherwise."""
    u = np.asarray(u, dtype=float)
    if u.ndim > 1 or (u.ndim == 1 and (x.ndim == 1 or u.shape[0] != x.shape[0])):
        raise DipcontrolError(f"u must be a scalar or have shape (N,) matching x, got {u.shape}")
    return u


class CartPendulum:
    """The nonlinear plant of a cart with N links for one set of :class:`Params` (closed form).

    Parameters
    ----------
    params : Params, optional
        Any number of links; default ``Params()`` (the double).
    """

    def __init__(self, params: Params | None = None) -> None:
        self.params = params if params is not None else Params()
        p = self.params
        m = np.array([k.m for k in p.links])
        self._L = np.array([k.L for k in p.links])
        self._l = np.array([k.l for k in p.links])
        self._m, self._J = m, np.array([k.J for k in p.links])
        self._b = np.array([k.b for k in p.links])
        beyond = np.concatenate([np.cumsum(m[::-1])[::-1][1:], [0.0]])
        self._h = m * self._l + self._L * beyond
        c = np.triu(np.outer(self._L, self._h), 1)
        self._c = c + c.T + np.diag(self._J + m * self._l**2 + self._L**2 * beyond)
        self._total = p.M + m.sum()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params!r})"

    @property
    def n_links(self) -> int:
        """Number of links N."""
        return self.params.n_links

    @property
    def n_states(self) -> int:
        """2 N + 2."""
        return 2 * self.params.n_links + 2

    def mass_matrix(self, q: np.ndarray | list) -> np.ndarray:
        """Mass matrix M(q), (N+1, N+1) for q = [x, theta1..thetaN] of shape (N+1,), else (k, N+1, N+1)."""
        q = np.asarray(q, dtype=float)
        n = self.n_links + 1
        if q.shape[-1:] != (n,) or q.ndim > 2:
            raise DipcontrolError(
                f"q must have shape ({n},) or (N, {n}) [x, theta1..theta{n - 1}], got {q.shape}"
            )
        th = q[..., 1:]
        out = np.empty((*q.shape[:-1], n, n))
        out[..., 0, 0] = self._total
        out[..., 0, 1:] = out[..., 1:, 0] = self._h * np.cos(th)
        out[..., 1:, 1:] = self._c * np.cos(th[..., :, None] - th[..., None, :])
        return out

    def forcing(self, x: np.ndarray | list, u: np.ndarray | float = 0.0) -> np.ndarray:
        """Right-hand side F(q, qd, u) of ``M(q) qdd = F``, shape (N+1,) or (k, N+1) (N, N m)."""
        x = check_states(x, self.n_links)
        u = check_inputs(u, x)
        th, w = x[..., 2::2], x[..., 3::2]
        w_prev = np.concatenate([np.zeros_like(w[..., :1]), w[..., :-1]], axis=-1)
        tau = self._b * (w - w_prev)
        tau_next = np.concatenate([tau[..., 1:], np.zeros_like(tau[..., :1])], axis=-1)
        sin_rel = np.sin(th[..., :, None] - th[..., None, :])
        out = np.empty((*x.shape[:-1], self.n_links + 1))
        out[..., 0] = u - self.params.b0 * x[..., 1] + np.sum(self._h * np.sin(th) * w**2, axis=-1)
        coriolis = np.einsum("...ik,...k->...i", self._c * sin_rel, w**2)
        out[..., 1:] = self.params.g * self._h * np.sin(th) - coriolis - (tau - tau_next)
        return out

    def accelerations(self, x: np.ndarray | list, u: np.ndarray | float = 0.0) -> np.ndarray:
        """``[xddot, theta1ddot, ..., thetaNddot]`` (m/s^2, rad/s^2), shape (N+1,) or (k, N+1)."""
        x = check_states(x, self.n_links)
        mm = self.mass_matrix(x[..., 0::2])
        return np.linalg.solve(mm, self.forcing(x, u)[..., None])[..., 0]

    def dynamics(self, x: np.ndarray | list, u: np.ndarray | float = 0.0) -> np.ndarray:
        """State derivative dx/dt, same shape as ``x`` ((2N+2,) or (k, 2N+2)); ``u`` scalar or (k,)."""
        x = check_states(x, self.n_links)
        out = np.empty_like(x)
        out[..., 0::2] = x[..., 1::2]
        out[..., 1::2] = self.accelerations(x, u)
        return out

    def _kinematics(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        """Hinges (..., N+1, 2) with the tip last, centres of mass (..., N, 2) and their velocities."""
        th, w = x[..., 2::2], x[..., 3::2]
        s, c = np.sin(th), np.cos(th)
        zero = np.zeros_like(x[..., :1])
        hx = x[..., :1] + np.concatenate([zero, np.cumsum(self._L * s, axis=-1)], axis=-1)
        hy = np.concatenate([zero, np.cumsum(self._L * c, axis=-1)], axis=-1)
        hvx = x[..., 1:2] + np.concatenate([zero, np.cumsum(self._L * c * w, axis=-1)], axis=-1)
        hvy = np.concatenate([zero, -np.cumsum(self._L * s * w, axis=-1)], axis=-1)
        com = np.stack([hx[..., :-1] + self._l * s, hy[..., :-1] + self._l * c], axis=-1)
        com_v = np.stack([hvx[..., :-1] + self._l * c * w, hvy[..., :-1] - self._l * s * w], axis=-1)
        return np.stack([hx, hy], axis=-1), com, com_v

    def energy(self, x: np.ndarray | list) -> Energy:
        """Kinetic and potential energy of states (2N+2,) or (k, 2N+2), from the points' velocities;
        V = 0 at hinge height."""
        x = check_states(x, self.n_links)
        _, com, com_v = self._kinematics(x)
        w = x[..., 3::2]
        kinetic = 0.5 * self.params.M * x[..., 1] ** 2 + 0.5 * np.sum(
            self._m * np.sum(com_v**2, axis=-1) + self._J * w**2, axis=-1
        )
        potential = self.params.g * np.sum(self._m * com[..., 1], axis=-1)
        return Energy(np.asarray(kinetic, dtype=float), np.asarray(potential, dtype=float))

    def positions(self, x: np.ndarray | list) -> dict[str, np.ndarray]:
        """Points for drawing (:func:`point_names`) -> (x, y) of shape (2,) or (k, 2), m."""
        x = check_states(x, self.n_links)
        hinges, com, _ = self._kinematics(x)
        out = {"cart": hinges[..., 0, :]}
        for i in range(self.n_links):
            if i:
                out[f"hinge{i + 1}"] = hinges[..., i, :]
            out[f"com{i + 1}"] = com[..., i, :]
        out["tip"] = hinges[..., -1, :]
        return out

    def equilibria(self) -> dict[str, tuple[float, ...]]:
        """The 2^N equilibria's angles by name (see :func:`equilibria`)."""
        return equilibria(self.n_links)

    def equilibrium(self, name: str = "upright", cart_position: float = 0.0) -> np.ndarray:
        """State (2N+2,) of a named equilibrium (``"upright"``, ``"down-up-up"``, ...)."""
        table = self.equilibria()
        if name not in table:
            raise DipcontrolError(f"unknown equilibrium {name!r}; known: {', '.join(table)}")
        x = np.zeros(self.n_states)
        x[0] = cart_position
        x[2::2] = table[name]
        return x

    def residual_jacobian(self, x: np.ndarray, qdd: np.ndarray, u: float) -> tuple[np.ndarray, ...]:
        """dR/dq, dR/dqd (N+1, N+1) and dR/du (N+1,) of ``R = M(q) qdd - F(q, qd, u)`` at one state."""
        th, w = x[2::2], x[3::2]
        xdd, thdd = qdd[0], qdd[1:]
        diff = th[:, None] - th[None, :]
        cs, cc = self._c * np.sin(diff), self._c * np.cos(diff)
        h, n = self._h, self.n_links
        dq, dqd = np.zeros((n + 1, n + 1)), np.zeros((n + 1, n + 1))
        dq[0, 1:] = -h * np.sin(th) * thdd - h * np.cos(th) * w**2
        dqd[0, 0] = self.params.b0
        dqd[0, 1:] = -2 * h * np.sin(th) * w
        diag = -h * np.sin(th) * xdd - cs @ thdd + cc @ w**2 - self.params.g * h * np.cos(th)
        dq[1:, 1:] = cs * thdd[None, :] - cc * (w**2)[None, :] + np.diag(diag)
        b_next = np.concatenate([self._b[1:], [0.0]])
        friction = np.diag(self._b + b_next) - np.diag(self._b[1:], 1) - np.diag(self._b[1:], -1)
        dqd[1:, 1:] = 2 * cs * w[None, :] + friction
        du = np.zeros(n + 1)
        du[0] = -1.0
        return dq, dqd, du

    def linearize(self, x_eq: np.ndarray | list | str | None = None, u_eq: float = 0.0) -> LinearModel:
        """Exact Jacobians A = df/dx (2N+2, 2N+2), B = df/du (2N+2, 1) at ``x_eq`` (a state or a name).

        ``d qdd / dz = -M^-1 dR/dz`` of the residual ``R = M(q) qdd - F`` at the point's own
        accelerations, exact at any state. The output is ``y = [x, theta1, ..., thetaN]``.
        """
        name = "upright" if x_eq is None else (x_eq if isinstance(x_eq, str) else "custom")
        x0 = self.equilibrium(name) if name != "custom" else check_states(x_eq, self.n_links)
        if x0.ndim != 1:
            raise DipcontrolError(f"x_eq must be one state of shape ({self.n_states},), got {x0.shape}")
        u0 = float(u_eq)
        dr_dq, dr_dqd, dr_du = self.residual_jacobian(x0, self.accelerations(x0, u0), u0)
        n = self.n_states
        minv = np.linalg.inv(self.mass_matrix(x0[0::2]))
        a = np.zeros((n, n))
        b = np.zeros((n, 1))
        pos, vel = list(range(0, n, 2)), list(range(1, n, 2))
        a[pos, vel] = 1.0
        a[np.ix_(vel, pos)] = -minv @ dr_dq
        a[np.ix_(vel, vel)] = -minv @ dr_dqd
        b[vel, 0] = -minv @ dr_du
        c = np.zeros((len(pos), n))
        c[range(len(pos)), pos] = 1.0
        return LinearModel(
            A=a, B=b, C=c, D=np.zeros((len(pos), 1)), x_eq=x0, u_eq=u0, params=self.params, equilibrium=name
        )
