"""Swing-up: the CasADi model, the collocation planner, TVLQR tracking and the closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from dipcontrol import DoublePendulumCart, Params

PLANTS = {
    "habib-ayankoso": Params.preset("habib-ayankoso"),
    "uniform-rods": Params.preset("uniform-rods"),
    "friction": Params(M=1.2, m1=0.4, m2=0.25, b0=0.5, b1=0.01, b2=0.02),
}


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_casadi_model_equals_dynamics(name, rng):
    """The CasADi expressions (generated from the same derivation) equal ``dynamics`` to 1e-12."""
    from dipcontrol.casadi_model import dynamics_function

    params = PLANTS[name]
    plant = DoublePendulumCart(params)
    X = rng.uniform(-1, 1, (300, 6)) * [1, 3, 7, 10, 7, 10]
    U = rng.uniform(-60, 60, 300)
    want = plant.dynamics(X, U)
    got = np.array(dynamics_function().map(300)(X.T, U[None], np.array(params.as_tuple())[:, None])).T
    assert np.abs(got - want).max() <= 1e-12 * max(1.0, np.abs(want).max())


def test_casadi_jacobian_equals_linearize(rng):
    """CasADi's derivative of the generated model equals the exact Jacobians of ``linearize``."""
    import casadi as ca

    from dipcontrol.casadi_model import dynamics_function

    params = PLANTS["friction"]
    plant = DoublePendulumCart(params)
    x, u = ca.SX.sym("x", 6), ca.SX.sym("u")
    f = dynamics_function()(x, u, ca.DM(params.as_tuple()))
    jac = ca.Function("dip_jacobian", [x, u], [ca.jacobian(f, x), ca.jacobian(f, u)])
    for _ in range(5):
        x0, u0 = rng.uniform(-2, 2, 6), float(rng.uniform(-20, 20))
        A, B = (np.array(m) for m in jac(x0, u0))
        lin = plant.linearize(x0, u0)
        assert np.allclose(A, lin.A, rtol=1e-10, atol=1e-10)
        assert np.allclose(B, lin.B, rtol=1e-10, atol=1e-10)


def test_import_dipcontrol_does_not_import_casadi():
    import subprocess
    import sys

    code = "import sys, dipcontrol; from dipcontrol import controllers, sim; print('casadi' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
