"""Symbolic Euler-Lagrange derivation of a cart with a chain of N links (SymPy; N = 2 by default).

This is the single source of the equations of motion. It is imported only on demand
(derivation, LaTeX, code generation, checks): ``import dipcontrol`` and simulation never import
SymPy; they run the NumPy code that :mod:`dipcontrol.model.codegen` generated from this derivation.

Geometry (see :mod:`dipcontrol.model.params` for the symbols): cart and hinge 1 at ``(x, 0)``;
hinge i+1 at hinge i ``+ L_i (sin th_i, cos th_i)``; centre of mass of link i at hinge i
``+ l_i (sin th_i, cos th_i)``; the tip at hinge N+1. Angles are absolute, from the upward
vertical. Viscous friction enters through the Rayleigh dissipation function
``D = (b0 xd^2 + sum_i b_i (th_i d - th_{i-1} d)^2) / 2`` with ``th_0 = 0``, so that

    d/dt dL/dqd - dL/dq + dD/dqd = [u, 0, ..., 0],   L = T - V.

The equations are written ``M(q) qdd = F(q, qd, u)``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import sympy as sp

from dipcontrol.model.params import param_names

#: Names of the physical parameters, in the order the generated functions take them.
PARAM_NAMES = param_names(2)


@dataclass(frozen=True)
class SymbolicModel:
    """The derived model as SymPy objects.

    Attributes
    ----------
    params : dict of name -> Symbol (all positive or nonnegative reals)
    q, qd, qdd : (N+1)x1 Matrices of Symbols ``x, theta1, ..., thetaN`` and their derivatives
    u : Symbol, horizontal force on the cart (N)
    T, V : kinetic and potential energy (J); V = 0 at the hinge height
    mass_matrix : (N+1)x(N+1) Matrix M(q)
    forcing : (N+1)x1 Matrix F(q, qd, u) (gravity, Coriolis/centrifugal, friction, input)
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
    def n_links(self) -> int:
        """Number of links N."""
        return len(self.q) - 1

    @property
    def state(self) -> sp.Matrix:
        """State vector ``[x, xd, th1, th1d, ..., thN, thNd]`` as a (2N + 2)x1 Matrix."""
        return sp.Matrix([s for pair in zip(self.q, self.qd, strict=True) for s in pair])

    def linearization(self, *angles: sp.Expr) -> tuple[sp.Matrix, sp.Matrix]:
        """Symbolic A (2N+2 square) and B (2N+2 x 1) at the equilibrium ``(0, angles)``.

        ``angles`` are ``theta1, ..., thetaN`` (each 0 or pi; all 0 when none are given). At an
        equilibrium qd = qdd = 0 and u = 0, so d(qdd)/dz = M^-1 dF/dz exactly.
        """
        n = self.n_links
        angles = angles or (0,) * n
        if len(angles) != n:
            raise ValueError(f"give {n} angles (theta1..theta{n}), got {len(angles)}")
        subs = {self.q[0]: 0, self.u: 0, **dict(zip(self.q[1:], angles, strict=True))}
        subs.update({s: 0 for s in self.qd})
        minv = self.mass_matrix.subs(subs).inv()
        state = self.state
        dacc_dx = sp.simplify(minv * self.forcing.jacobian(state).subs(subs))
        dacc_du = sp.simplify(minv * self.forcing.diff(self.u).subs(subs))
        a = sp.zeros(2 * n + 2, 2 * n + 2)
        b = sp.zeros(2 * n + 2, 1)
        for i in range(n + 1):
            a[2 * i, 2 * i + 1] = 1
            a[2 * i + 1, :] = dacc_dx[i, :]
            b[2 * i + 1, 0] = dacc_du[i, 0]
        return a, b

    def latex(self, *angles: sp.Expr) -> dict[str, str]:
        """LaTeX of T, V, M(q), F(q, qd, u) and A, B at the equilibrium ``angles`` (theta1..thetaN)."""
        a, b = self.linearization(*angles)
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


@functools.lru_cache(maxsize=8)
def derive(n_links: int = 2) -> SymbolicModel:
    """Derive T, V and the Euler-Lagrange equations of a cart with ``n_links`` links (cached).

    Parameters
    ----------
    n_links : int
        Number of links N >= 1 (about 1 s for the double, a few seconds for N = 4).

    Returns
    -------
    SymbolicModel
        With ``q = [x, theta1, ..., thetaN]`` and the parameters of :func:`param_names` (N).
    """
    if not (isinstance(n_links, int) and n_links >= 1):
        raise ValueError(f"n_links must be an integer >= 1, got {n_links!r}")
    names = param_names(n_links)
    params = {name: sp.Symbol(name, positive=True) for name in names[: 4 * n_links + 2]}
    params.update({name: sp.Symbol(name, nonnegative=True) for name in names[4 * n_links + 2 :]})
    p = params
    idx = range(1, n_links + 1)
    q = sp.Matrix([sp.Symbol("x", real=True), *(sp.Symbol(f"theta{i}", real=True) for i in idx)])
    qd = sp.Matrix([sp.Symbol("xdot", real=True), *(sp.Symbol(f"theta{i}dot", real=True) for i in idx)])
    qdd = sp.Matrix([sp.Symbol("xddot", real=True), *(sp.Symbol(f"theta{i}ddot", real=True) for i in idx)])
    u = sp.Symbol("u", real=True)

    # Positions as functions of time, so that velocities come from differentiation.
    t = sp.Symbol("t", real=True)
    qt = [sp.Function(str(s))(t) for s in q]
    xt, tht = qt[0], qt[1:]

    def speed2(point: tuple[sp.Expr, sp.Expr]) -> sp.Expr:
        return sp.diff(point[0], t) ** 2 + sp.diff(point[1], t) ** 2

    def along(base: tuple[sp.Expr, sp.Expr], length: sp.Expr, th: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
        return (base[0] + length * sp.sin(th), base[1] + length * sp.cos(th))

    hinge: tuple[sp.Expr, sp.Expr] = (xt, sp.Integer(0))
    points_t: dict[str, tuple[sp.Expr, sp.Expr]] = {}
    T_t = sp.Rational(1, 2) * p["M"] * sp.diff(xt, t) ** 2
    V_t = sp.Integer(0)
    D_t = p["b0"] * sp.diff(xt, t) ** 2
    for i, th in enumerate(tht, start=1):
        if i > 1:
            points_t[f"hinge{i}"] = hinge
        com = along(hinge, p[f"l{i}"], th)
        points_t[f"com{i}"] = com
        th_d = sp.diff(th, t)
        T_t += sp.Rational(1, 2) * p[f"m{i}"] * speed2(com) + sp.Rational(1, 2) * p[f"J{i}"] * th_d**2
        V_t += p[f"m{i}"] * com[1]
        D_t += p[f"b{i}"] * (th_d if i == 1 else th_d - sp.diff(tht[i - 2], t)) ** 2
        hinge = along(hinge, p[f"L{i}"], th)
    points_t["tip"] = hinge
    V_t = p["g"] * V_t
    D_t = sp.Rational(1, 2) * D_t
    L_t = T_t - V_t

    # Replace functions of time by plain symbols (highest derivatives first).
    to_symbols = {}
    for f, s0, s1, s2 in zip(qt, q, qd, qdd, strict=True):
        to_symbols[sp.diff(f, t, 2)] = s2
        to_symbols[sp.diff(f, t)] = s1
        to_symbols[f] = s0

    def plain(expr: sp.Expr) -> sp.Expr:
        return sp.expand(expr.subs(to_symbols))

    generalized_force = [u] + [0] * n_links
    residual = []
    for f, gf in zip(qt, generalized_force, strict=True):
        el = sp.diff(sp.diff(L_t, sp.diff(f, t)), t) - sp.diff(L_t, f) + sp.diff(D_t, sp.diff(f, t)) - gf
        residual.append(plain(el))
    residual = sp.Matrix(residual)
    mass = sp.simplify(residual.jacobian(qdd))
    forcing = sp.simplify(-residual.subs({s: 0 for s in qdd}))

    def point(pt: tuple[sp.Expr, sp.Expr]) -> tuple[sp.Expr, sp.Expr]:
        return (pt[0].subs(to_symbols), pt[1].subs(to_symbols))

    order = ["cart"] + [n for i in idx for n in ((f"hinge{i}",) if i > 1 else ()) + (f"com{i}",)] + ["tip"]
    points = {"cart": (q[0], sp.Integer(0)), **{n: point(points_t[n]) for n in order[1:]}}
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
        points={n: points[n] for n in order},
    )
