"""Nonlinear model of the double inverted pendulum on a cart (NumPy, vectorised).

State ``x = [x, xdot, theta1, theta1dot, theta2, theta2dot]`` (m, m/s, rad, rad/s, rad, rad/s),
angles absolute from the upward vertical, positive towards +x; input ``u`` = horizontal force on
the cart (N). The equations ``M(q) qdd = F(q, qd, u)`` come from the Lagrangian
(:mod:`dipcontrol.model.symbolic`) through the generated module :mod:`dipcontrol.model._generated`; only the
3x3 symmetric solve is written here (closed-form adjugate: an order of magnitude faster than a
batched ``numpy.linalg.solve`` on ``(N, 3, 3)`` stacks, and compilable by Numba).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dipcontrol.errors import DipcontrolError
from dipcontrol.model import _generated as gen
from dipcontrol.model.linear import LinearModel
from dipcontrol.model.params import Params

EQUILIBRIA: dict[str, tuple[float, float]] = {
    "upright": (0.0, 0.0),
    "down-down": (np.pi, np.pi),
    "up-down": (0.0, np.pi),
    "down-up": (np.pi, 0.0),
}
"""Angles (theta1, theta2) of the four equilibria, by name."""

POINT_NAMES = ("cart", "com1", "hinge2", "com2", "tip")
"""Names of the points :meth:`DoublePendulumCart.positions` returns, in order."""


def solve_symmetric3(m11, m12, m13, m22, m23, m33, f1, f2, f3):
    """Solve the symmetric 3x3 system ``M a = f`` by the adjugate (elementwise over arrays)."""
    c11 = m22 * m33 - m23 * m23
    c12 = m13 * m23 - m12 * m33
    c13 = m12 * m23 - m13 * m22
    c22 = m11 * m33 - m13 * m13
    c23 = m12 * m13 - m11 * m23
    c33 = m11 * m22 - m12 * m12
    inv_det = 1.0 / (m11 * c11 + m12 * c12 + m13 * c13)
    return (
        (c11 * f1 + c12 * f2 + c13 * f3) * inv_det,
        (c12 * f1 + c22 * f2 + c23 * f3) * inv_det,
        (c13 * f1 + c23 * f2 + c33 * f3) * inv_det,
    )


@dataclass(frozen=True)
class Energy:
    """Kinetic, potential and total energy (J), each of the batch shape of the states."""

    kinetic: np.ndarray
    potential: np.ndarray

    @property
    def total(self) -> np.ndarray:
        """Kinetic plus potential energy (J)."""
        return self.kinetic + self.potential


def _states(x: np.ndarray | list) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.shape[-1:] != (6,) or arr.ndim > 2:
        raise DipcontrolError(
            f"state must have shape (6,) or (N, 6) [x, xdot, theta1, theta1dot, theta2, theta2dot],"
            f" got {arr.shape}"
        )
    return arr


class DoublePendulumCart:
    """The nonlinear cart-double-pendulum plant for one set of :class:`Params`.

    State ``x = [x, xdot, theta1, theta1dot, theta2, theta2dot]`` (m, m/s, rad, rad/s, rad,
    rad/s), both angles absolute and measured from upright; input: the force ``u`` on the cart
    (N). The dynamics are generated from the one SymPy derivation (:mod:`dipcontrol.model.symbolic`).

    Parameters
    ----------
    params : Params, optional
        The physical parameters; default ``Params()``.

    Attributes
    ----------
    params : Params
        The physical parameters.
    n_states : int
        6.
    """

    n_states = 6

    def __init__(self, params: Params | None = None) -> None:
        self.params = params if params is not None else Params()
        self._p = self.params.as_tuple()

    def __repr__(self) -> str:
        return f"DoublePendulumCart({self.params!r})"

    def mass_matrix(self, q: np.ndarray | list) -> np.ndarray:
        """Mass matrix M(q), shape (3, 3) for q = [x, theta1, theta2] of shape (3,), else (N, 3, 3)."""
        q = np.asarray(q, dtype=float)
        if q.shape[-1:] != (3,) or q.ndim > 2:
            raise DipcontrolError(f"q must have shape (3,) or (N, 3) [x, theta1, theta2], got {q.shape}")
        m11, m12, m13, m22, m23, m33 = np.broadcast_arrays(*gen.mass_matrix(self._p, q[..., 1], q[..., 2]))
        rows = [[m11, m12, m13], [m12, m22, m23], [m13, m23, m33]]
        return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)

    def accelerations(self, x: np.ndarray, u: np.ndarray | float = 0.0) -> tuple:
        """(xddot, theta1ddot, theta2ddot) for states (..., 6) and forces u (N)."""
        s = x.T if x.ndim == 2 else x
        mm = gen.mass_matrix(self._p, s[2], s[4])
        f = gen.forcing(self._p, s[0], s[1], s[2], s[3], s[4], s[5], u)
        return solve_symmetric3(*mm, *f)

    def dynamics(self, x: np.ndarray | list, u: np.ndarray | float = 0.0) -> np.ndarray:
        """State derivative dx/dt, same shape as ``x`` ((6,) or (N, 6)); ``u`` scalar or (N,)."""
        x = _states(x)
        u = np.asarray(u, dtype=float)
        if u.ndim > 1 or (u.ndim == 1 and (x.ndim == 1 or u.shape[0] != x.shape[0])):
            raise DipcontrolError(f"u must be a scalar or have shape (N,) matching x, got {u.shape}")
        acc = self.accelerations(x, u)
        out = np.empty_like(x)
        out[..., 0] = x[..., 1]
        out[..., 2] = x[..., 3]
        out[..., 4] = x[..., 5]
        out[..., 1], out[..., 3], out[..., 5] = acc
        return out

    def energy(self, x: np.ndarray | list) -> Energy:
        """Kinetic and potential energy of states (6,) or (N, 6); V = 0 at hinge height."""
        s = _states(x).T
        kinetic, potential = gen.energy(self._p, *s)
        return Energy(np.asarray(kinetic, dtype=float), np.asarray(potential, dtype=float))

    def positions(self, x: np.ndarray | list) -> dict[str, np.ndarray]:
        """Points for drawing: ``cart, com1, hinge2, com2, tip`` -> (x, y) of shape (2,) or (N, 2), m."""
        s = _states(x)
        coords = np.broadcast_arrays(*gen.points(self._p, s[..., 0], s[..., 2], s[..., 4]))
        return {
            name: np.stack([coords[2 * i], coords[2 * i + 1]], axis=-1) for i, name in enumerate(POINT_NAMES)
        }

    def equilibrium(self, name: str = "upright", cart_position: float = 0.0) -> np.ndarray:
        """State (6,) of a named equilibrium: upright, down-down, up-down or down-up."""
        if name not in EQUILIBRIA:
            raise DipcontrolError(f"unknown equilibrium {name!r}; known: {', '.join(EQUILIBRIA)}")
        th1, th2 = EQUILIBRIA[name]
        return np.array([cart_position, 0.0, th1, 0.0, th2, 0.0])

    def linearize(self, x_eq: np.ndarray | list | str | None = None, u_eq: float = 0.0) -> LinearModel:
        """Exact Jacobians A = df/dx (6, 6), B = df/du (6, 1) at ``x_eq`` (a state or a name).

        Uses the symbolic derivatives of the residual ``R = M(q) qdd - F``:
        ``d qdd / dz = -M^-1 dR/dz`` at the point's own accelerations, exact at any state.
        The output is ``y = [x, theta1, theta2]`` (C, D as in the course report).
        """
        name = "upright" if x_eq is None else (x_eq if isinstance(x_eq, str) else "custom")
        x0 = self.equilibrium(name) if name != "custom" else _states(x_eq)
        if x0.ndim != 1:
            raise DipcontrolError(f"x_eq must be one state of shape (6,), got {x0.shape}")
        u0 = float(u_eq)
        acc = self.accelerations(x0, u0)
        jac = np.asarray(np.broadcast_arrays(*gen.residual_jacobian(self._p, *x0, *acc, u0)), float)
        dr_dq, dr_dqd, dr_du = jac[:9].reshape(3, 3), jac[9:18].reshape(3, 3), jac[18:]
        minv = np.linalg.inv(self.mass_matrix(x0[[0, 2, 4]]))
        a = np.zeros((6, 6))
        b = np.zeros((6, 1))
        pos, vel = [0, 2, 4], [1, 3, 5]
        a[pos, vel] = 1.0
        a[np.ix_(vel, pos)] = -minv @ dr_dq
        a[np.ix_(vel, vel)] = -minv @ dr_dqd
        b[vel, 0] = -minv @ dr_du
        c = np.zeros((3, 6))
        c[[0, 1, 2], pos] = 1.0
        return LinearModel(
            A=a, B=b, C=c, D=np.zeros((3, 1)), x_eq=x0, u_eq=u0, params=self.params, equilibrium=name
        )
