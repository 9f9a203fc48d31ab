"""The plant's equations of motion as CasADi functions, for trajectory optimisation.

The expressions come from :mod:`dipcontrol.model._generated_casadi`, which :mod:`dipcontrol.model.codegen`
prints from the one SymPy derivation (:func:`dipcontrol.model.symbolic.derive`) exactly as it prints
the NumPy module the simulators run; the 3x3 solve is :func:`dipcontrol.model.plant.solve_symmetric3`,
the same closed-form adjugate as :meth:`DoublePendulumCart.dynamics`. CasADi is imported here
only, and this module is not imported by ``import dipcontrol``.

State ``x = [x, xdot, theta1, theta1dot, theta2, theta2dot]`` (m, m/s, rad, rad/s), force
``u`` (N), parameters ``p`` (13,) in the order of :data:`dipcontrol.model.symbolic.PARAM_NAMES`
(:meth:`Params.as_tuple`).
"""

from __future__ import annotations

import functools
from typing import Any

from dipcontrol.model import _generated_casadi as gen
from dipcontrol.model.plant import solve_symmetric3

N_PARAMS = 13
"""Number of physical parameters (the length of ``Params.as_tuple()``)."""


def dynamics_expr(x: Any, u: Any, p: Any) -> Any:
    """dx/dt (6x1 CasADi expression) of a state x (6x1), a force u (1x1) and parameters p (13x1)."""
    import casadi as ca

    pp = [p[i] for i in range(N_PARAMS)]
    mm = gen.mass_matrix(pp, x[2], x[4])
    f = gen.forcing(pp, x[0], x[1], x[2], x[3], x[4], x[5], u)
    acc = solve_symmetric3(*mm, *f)
    return ca.vertcat(x[1], acc[0], x[3], acc[1], x[5], acc[2])


@functools.lru_cache(maxsize=1)
def dynamics_function() -> Any:
    """The CasADi Function ``f(x (6), u (1), p (13)) -> dx/dt (6)`` (SX, built once and cached)."""
    import casadi as ca

    x = ca.SX.sym("x", 6)
    u = ca.SX.sym("u")
    p = ca.SX.sym("p", N_PARAMS)
    return ca.Function("dip_dynamics", [x, u, p], [dynamics_expr(x, u, p)], ["x", "u", "p"], ["xdot"])
