"""Symbolic Euler-Lagrange derivation of the double inverted pendulum on a cart (SymPy).

This is the single source of the equations of motion. It is imported only on demand
(derivation, LaTeX, code generation, checks): ``import dipcontrol`` and simulation never import
SymPy; they run the NumPy code that :mod:`dipcontrol.model.codegen` generated from this derivation.

Geometry (see :mod:`dipcontrol.model.params` for the symbols): cart at ``(x, 0)``; centre of mass of
link 1 at ``(x + l1 sin th1, l1 cos th1)``; hinge 2 at ``(x + L1 sin th1, L1 cos th1)``; centre of
mass of link 2 at hinge 2 ``+ (l2 sin th2, l2 cos th2)``; tip at hinge 2 ``+ (L2 sin th2, L2 cos th2)``.
Angles are absolute, from the upward vertical. Viscous friction enters through the Rayleigh
dissipation function ``D = (b0 xd^2 + b1 th1d^2 + b2 (th2d - th1d)^2) / 2``, so that

    d/dt dL/dqd - dL/dq + dD/dqd = [u, 0, 0],   L = T - V.

The equations are written ``M(q) qdd = F(q, qd, u)``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import sympy as sp

PARAM_NAMES = ("M", "m1", "m2", "L1", "L2", "l1", "l2", "J1", "J2", "g", "b0", "b1", "b2")
"""Names of the physical parameters, in the order the generated functions take them."""


@dataclass(frozen=True)
class SymbolicModel:
    """The derived model as SymPy objects.

    Attributes
    ----------
    params : dict of name -> Symbol (all positive or nonnegative reals)
    q, qd, qdd : 3x1 Matrices of Symbols ``x, theta1, theta2`` and their derivatives
    u : Symbol, horizontal force on the cart (N)
    T, V : kinetic and potential energy (J); V = 0 at the hinge height
    mass_matrix : 3x3 Matrix M(q)
    forcing : 3x1 Matrix F(q, qd, u) (gravity, Coriolis/centrifugal, friction, input)
    points : dict name -> (x, y) expressions of the drawn points
    """

    params: dict[str, sp.Symbol]
    q: sp.Matrix
    qd: sp.Matrix
    qdd: sp.Matrix
    u: sp.Symbol
    T: sp.Expr
    V: sp.Expr
    mass_matrix: sp.Matrix
    forcing: sp.Matrix
    points: dict[str, tuple[sp.Expr, sp.Expr]]

    @property
    def state(self) -> sp.Matrix:
        """State vector ``[x, xd, th1, th1d, th2, th2d]`` as a 6x1 Matrix."""
        q, qd = self.q, self.qd
        return sp.Matrix([q[0], qd[0], q[1], qd[1], q[2], qd[2]])

    def linearization(self, theta1: sp.Expr = 0, theta2: sp.Expr = 0) -> tuple[sp.Matrix, sp.Matrix]:
        """Symbolic A (6x6) and B (6x1) at the equilibrium ``(x, th1, th2) = (0, theta1, theta2)``.

        At an equilibrium qd = qdd = 0 and u = 0, so d(qdd)/dz = M^-1 dF/dz exactly.
        """
        subs = {
            self.q[0]: 0,
            self.q[1]: theta1,
            self.q[2]: theta2,
            self.qd[0]: 0,
            self.qd[1]: 0,
            self.qd[2]: 0,
            self.u: 0,
        }
        minv = self.mass_matrix.subs(subs).inv()
        state = self.state
        dacc_dx = sp.simplify(minv * self.forcing.jacobian(state).subs(subs))
        dacc_du = sp.simplify(minv * self.forcing.diff(self.u).subs(subs))
        a = sp.zeros(6, 6)
        b = sp.zeros(6, 1)
        for i in range(3):
            a[2 * i, 2 * i + 1] = 1
            a[2 * i + 1, :] = dacc_dx[i, :]
            b[2 * i + 1, 0] = dacc_du[i, 0]
        return a, b

    def latex(self, theta1: sp.Expr = 0, theta2: sp.Expr = 0) -> dict[str, str]:
        """LaTeX of T, V, M(q), F(q, qd, u) and A, B at the equilibrium (theta1, theta2)."""
        a, b = self.linearization(theta1, theta2)
        names = {s: r"\dot{x}" if i == 0 else rf"\dot{{\theta}}_{{{i}}}" for i, s in enumerate(self.qd)}
        names.update(
            {s: r"\ddot{x}" if i == 0 else rf"\ddot{{\theta}}_{{{i}}}" for i, s in enumerate(self.qdd)}
        )
        exprs = {
            "T": self.T,
            "V": self.V,
            "mass_matrix": self.mass_matrix,
            "forcing": self.forcing,
            "A": a,
            "B": b,
        }
        return {key: sp.latex(expr, symbol_names=names) for key, expr in exprs.items()}


@functools.lru_cache(maxsize=1)
def derive() -> SymbolicModel:
    """Derive T, V and the Euler-Lagrange equations of motion (cached; about 1 s)."""
    params = {name: sp.Symbol(name, positive=True) for name in PARAM_NAMES[:10]}
    params.update({name: sp.Symbol(name, nonnegative=True) for name in PARAM_NAMES[10:]})
    p = params
    x, th1, th2 = sp.symbols("x theta1 theta2", real=True)
    xd, th1d, th2d = sp.symbols("xdot theta1dot theta2dot", real=True)
    xdd, th1dd, th2dd = sp.symbols("xddot theta1ddot theta2ddot", real=True)
    u = sp.Symbol("u", real=True)
    q, qd, qdd = sp.Matrix([x, th1, th2]), sp.Matrix([xd, th1d, th2d]), sp.Matrix([xdd, th1dd, th2dd])

    # Positions as functions of time, so that velocities come from differentiation.
    t = sp.Symbol("t", real=True)
    qt = [sp.Function(n)(t) for n in ("x", "theta1", "theta2")]
    xt, th1t, th2t = qt
    hinge2 = (xt + p["L1"] * sp.sin(th1t), p["L1"] * sp.cos(th1t))
    com1 = (xt + p["l1"] * sp.sin(th1t), p["l1"] * sp.cos(th1t))
    com2 = (hinge2[0] + p["l2"] * sp.sin(th2t), hinge2[1] + p["l2"] * sp.cos(th2t))
    tip = (hinge2[0] + p["L2"] * sp.sin(th2t), hinge2[1] + p["L2"] * sp.cos(th2t))

    def speed2(point: tuple[sp.Expr, sp.Expr]) -> sp.Expr:
        return sp.diff(point[0], t) ** 2 + sp.diff(point[1], t) ** 2

    th1t_d, th2t_d = sp.diff(th1t, t), sp.diff(th2t, t)
    T_t = (
        sp.Rational(1, 2) * p["M"] * sp.diff(xt, t) ** 2
        + sp.Rational(1, 2) * p["m1"] * speed2(com1)
        + sp.Rational(1, 2) * p["J1"] * th1t_d**2
        + sp.Rational(1, 2) * p["m2"] * speed2(com2)
        + sp.Rational(1, 2) * p["J2"] * th2t_d**2
    )
    V_t = p["g"] * (p["m1"] * com1[1] + p["m2"] * com2[1])
    D_t = sp.Rational(1, 2) * (
        p["b0"] * sp.diff(xt, t) ** 2 + p["b1"] * th1t_d**2 + p["b2"] * (th2t_d - th1t_d) ** 2
    )
    L_t = T_t - V_t

    # Replace functions of time by plain symbols (highest derivatives first).
    to_symbols = {}
    for f, s0, s1, s2 in zip(qt, q, qd, qdd, strict=True):
        to_symbols[sp.diff(f, t, 2)] = s2
        to_symbols[sp.diff(f, t)] = s1
        to_symbols[f] = s0

    def plain(expr: sp.Expr) -> sp.Expr:
        return sp.expand(expr.subs(to_symbols))

    generalized_force = [u, 0, 0]
    residual = []
    for f, gf in zip(qt, generalized_force, strict=True):
        el = sp.diff(sp.diff(L_t, sp.diff(f, t)), t) - sp.diff(L_t, f) + sp.diff(D_t, sp.diff(f, t)) - gf
        residual.append(plain(el))
    residual = sp.Matrix(residual)
    mass = sp.simplify(residual.jacobian(qdd))
    forcing = sp.simplify(-residual.subs({s: 0 for s in qdd}))

    def point(pt: tuple[sp.Expr, sp.Expr]) -> tuple[sp.Expr, sp.Expr]:
        return (pt[0].subs(to_symbols), pt[1].subs(to_symbols))

    return SymbolicModel(
        params=params,
        q=q,
        qd=qd,
        qdd=qdd,
        u=u,
        T=sp.simplify(plain(T_t)),
        V=sp.simplify(plain(V_t)),
        mass_matrix=mass,
        forcing=forcing,
        points={
            "cart": (x, sp.Integer(0)),
            "com1": point(com1),
            "hinge2": point(hinge2),
            "com2": point(com2),
            "tip": point(tip),
        },
    )
