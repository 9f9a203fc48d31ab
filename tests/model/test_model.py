"""The nonlinear model against independent derivations, conservation laws and finite differences."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from _helpers import fd_jacobian
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from dipcontrol import DoublePendulumCart, LinearModel, Params
from dipcontrol.errors import DipcontrolError
from dipcontrol.model.chain import CartPendulum
from dipcontrol.model.params import Link
from dipcontrol.model.plant import EQUILIBRIA


def test_paper_linear_model_entries(paper_linear):
    """Habib & Ayankoso eq. (21)-(26): p, q, r, v, e, z, k, w, n to all printed digits."""
    A, B = paper_linear.A, paper_linear.B[:, 0]
    printed = {
        (1, 2): -10.3575,
        (1, 4): -0.1575,
        (3, 2): 53.0796,
        (3, 4): -9.9235,
        (5, 2): -34.0234,
        (5, 4): 36.2736,
    }
    for (i, j), value in printed.items():
        assert round(A[i, j], 4) == value
    assert [round(B[i], 4) for i in (1, 3, 5)] == [1.3820, -2.9358, -0.1531]
    # The paper's printed A has ones at (0,3), (2,2), (2,5) and a zero at (2,3) and (4,5):
    # typos. Integrator structure of the derivation:
    expected_ones = {(0, 1), (2, 3), (4, 5)}
    for i in (0, 2, 4):
        for j in range(6):
            assert A[i, j] == (1.0 if (i, j) in expected_ones else 0.0)


def _paper_coefficients(p: Params, printed_r: bool = False) -> dict[str, float]:
    """The paper's a_i, b_i, then p ... n of eq. (21)-(26), typed from the paper.

    The printed r has a sign typo: ``- b6 e / b5`` where eliminating xddot from eqs. (17)-(18)
    gives ``b5 th1dd - b6 th2dd = a0 g th1 - u``, i.e. ``r = b3 a1 g / b5 + b6 e / b5``
    (w and v, derived the same way, are printed with the right sign).
    """
    g = p.g
    a0 = p.M + p.m1 + p.m2
    a1 = (p.m1 + p.m2) * p.l1
    a2 = p.m1 * p.l1**2 + p.m2 * p.l1**2 + p.J1
    a3 = p.m2 * p.l2
    a4 = p.m2 * p.l1 * p.l2
    a5 = p.m2 * p.l2**2 + p.J2
    b1 = a4 * a1 / a3 - a2
    b2 = (a4 - a1 * a5 / a3) * (a2 * a0 / a1 - a1) - (a4 * a1 / a3 - a2) * (a3 - a4 * a0 / a1)
    b3, b4, b5, b6 = a0 / a1, a1 / a3, a2 * a0 / a1 - a1, a3 - a4 * a0 / a1
    n = -b1 / b2
    z = -b4 * b5 * a3 * g / b2
    e = (b1 * b3 * (a1 * g) + b5 * (a1 * g)) / b2
    sign = -1.0 if printed_r else 1.0
    r = b3 * a1 * g / b5 + sign * b6 * (b1 * b3 * (a1 * g) + b5 * (a1 * g)) / (b2 * b5)
    w = -1 / b5 - b6 * b1 / (b5 * b2)
    v = -b6 * b4 * a3 * g / b2
    q = -a3 * z / a0 - a1 * v / a0
    pp = -a3 * e / a0 - a1 * r / a0
    k = 1 / a0 - a3 * n / a0 - a1 * w / a0
    return {"p": pp, "q": q, "r": r, "v": v, "e": e, "z": z, "k": k, "w": w, "n": n}


@given(
    st.floats(0.2, 3),
    st.floats(0.05, 1),
    st.floats(0.05, 1),
    st.floats(0.1, 1),
    st.floats(0.1, 1),
    st.floats(1e-4, 0.05),
    st.floats(1e-4, 0.05),
)
@settings(max_examples=40, deadline=None)
def test_paper_closed_form_coefficients(M, m1, m2, l1, l2, J1, J2):
    """The paper's closed-form p..n (with l = L) equal our exact Jacobian for any parameters."""
    p = Params(M=M, m1=m1, m2=m2, L1=l1, l1=l1, L2=l2, l2=l2, J1=J1, J2=J2)
    lin = DoublePendulumCart(p).linearize()
    c = _paper_coefficients(p)
    got = {
        "p": lin.A[1, 2],
        "q": lin.A[1, 4],
        "r": lin.A[3, 2],
        "v": lin.A[3, 4],
        "e": lin.A[5, 2],
        "z": lin.A[5, 4],
        "k": lin.B[1, 0],
        "w": lin.B[3, 0],
        "n": lin.B[5, 0],
    }
    for key in c:
        assert got[key] == pytest.approx(c[key], rel=1e-9, abs=1e-12), key


def test_paper_printed_r_formula_has_a_sign_typo():
    """As printed, r and p give 34.46 and -5.89, not the paper's own 53.0796 and -10.3575."""
    c = _paper_coefficients(Params(), printed_r=True)
    assert round(c["r"], 2) == 34.46 and round(c["p"], 2) == -5.89
    fixed = _paper_coefficients(Params())
    assert (round(fixed["r"], 4), round(fixed["p"], 4)) == (53.0796, -10.3575)


def _japanese_eq37(p: Params, x: np.ndarray, F: float) -> tuple[np.ndarray, np.ndarray]:
    """Mass matrix and right-hand side of eq. (37) (half lengths l_i, hinge 2 at 2 l1)."""
    _, _, t1, w1, t2, w2 = x
    l1, l2, m1, m2 = p.l1, p.l2, p.m1, p.m2
    mm = np.array(
        [
            [p.M + m1 + m2, (m1 + 2 * m2) * l1 * np.cos(t1), m2 * l2 * np.cos(t2)],
            [
                (m1 + 2 * m2) * l1 * np.cos(t1),
                (m1 + 4 * m2) * l1**2 + p.J1,
                2 * m2 * l1 * l2 * np.cos(t1 - t2),
            ],
            [m2 * l2 * np.cos(t2), 2 * m2 * l1 * l2 * np.cos(t1 - t2), m2 * l2**2 + p.J2],
        ]
    )
    rhs = np.array(
        [
            F + (m1 + 2 * m2) * l1 * w1**2 * np.sin(t1) + m2 * l2 * w2**2 * np.sin(t2),
            (m1 + 2 * m2) * p.g * l1 * np.sin(t1) - 2 * m2 * l1 * l2 * w2**2 * np.sin(t1 - t2),
            m2 * p.g * l2 * np.sin(t2) + 2 * m2 * l1 * l2 * w1**2 * np.sin(t1 - t2),
        ]
    )
    return mm, rhs


def test_japanese_nonlinear_eq37(rng):
    p = Params.preset("uniform-rods")
    plant = DoublePendulumCart(p)
    for _ in range(20):
        x = rng.uniform(-3, 3, 6)
        F = rng.uniform(-20, 20)
        mm, rhs = _japanese_eq37(p, x, F)
        np.testing.assert_allclose(plant.mass_matrix(x[[0, 2, 4]]), mm, rtol=1e-13, atol=1e-15)
        acc = np.linalg.solve(mm, rhs)
        np.testing.assert_allclose(plant.dynamics(x, F)[[1, 3, 5]], acc, rtol=1e-11, atol=1e-11)


def test_japanese_linear_eq38_41():
    p = Params.uniform_rods(M=1.1, m1=0.4, m2=0.25, L1=0.6, L2=0.5)
    l1, l2, m1, m2 = p.l1, p.l2, p.m1, p.m2
    M0 = np.array(
        [
            [p.M + m1 + m2, (m1 + 2 * m2) * l1, m2 * l2],
            [(m1 + 2 * m2) * l1, (m1 + 4 * m2) * l1**2 + p.J1, 2 * m2 * l1 * l2],
            [m2 * l2, 2 * m2 * l1 * l2, m2 * l2**2 + p.J2],
        ]
    )
    A0 = np.diag([0.0, (m1 + 2 * m2) * p.g * l1, m2 * p.g * l2])
    B0 = np.array([[1.0], [0.0], [0.0]])
    # eq. (41) in the ordering [z, zdot]; permute to [x, xdot, th1, th1dot, th2, th2dot].
    A41 = np.block([[np.zeros((3, 3)), np.eye(3)], [np.linalg.solve(M0, A0), np.zeros((3, 3))]])
    B41 = np.vstack([np.zeros((3, 1)), np.linalg.solve(M0, B0)])
    perm = [0, 3, 1, 4, 2, 5]
    lin = DoublePendulumCart(p).linearize()
    np.testing.assert_allclose(lin.A, A41[np.ix_(perm, perm)], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lin.B, B41[perm], rtol=1e-12, atol=1e-14)


def test_course_report_B_matrix():
    """The course report's B (with its typo l_1 -> I_1 mended) for general links."""
    p = Params(M=0.9, m1=0.4, m2=0.3, L1=0.5, l1=0.2, L2=0.4, l2=0.15, J1=0.01, J2=0.004)
    M0, m1, m2, L1, l1, l2, I1, I2 = p.M, p.m1, p.m2, p.L1, p.l1, p.l2, p.J1, p.J2
    d = (
        I1 * I2 * (M0 + m1 + m2)
        + I1 * M0 * l2**2 * m2
        + I1 * l2**2 * m1 * m2
        + I2 * L1**2 * M0 * m2
        + I2 * L1**2 * m1 * m2
        - 2 * I2 * L1 * l1 * m1 * m2
        + I2 * M0 * l1**2 * m1
        + I2 * l1**2 * m1 * m2
        + M0 * l1**2 * l2**2 * m1 * m2
    )
    b_x = (I2 * m2 * L1**2 + m1 * m2 * l1**2 * l2**2 + I2 * m1 * l1**2 + I1 * m2 * l2**2 + I1 * I2) / d
    b_t1 = -(l1 * m1 * m2 * l2**2 + I2 * L1 * m2 + I2 * l1 * m1) / d
    b_t2 = -l2 * m2 * (m1 * l1**2 - L1 * m1 * l1 + I1) / d
    lin = DoublePendulumCart(p).linearize()
    np.testing.assert_allclose(lin.B[[1, 3, 5], 0], [b_x, b_t1, b_t2], rtol=1e-12)


def test_energy_conserved_frictionless(paper_plant):
    x0 = np.array([0.0, 0.5, 2.0, -1.0, -2.5, 3.0])
    e0 = paper_plant.energy(x0).total
    assert abs(e0) > 0.5
    sol = solve_ivp(
        lambda t, x: paper_plant.dynamics(x),
        (0, 10),
        x0,
        method="DOP853",
        rtol=1e-13,
        atol=1e-13,
        dense_output=False,
        t_eval=np.linspace(0, 10, 401),
    )
    assert sol.success
    assert np.ptp(sol.y[2]) > 2 and np.ptp(sol.y[4]) > 2  # large, irregular motion
    drift = np.abs(paper_plant.energy(sol.y.T).total - e0) / abs(e0)
    assert drift.max() < 1e-9


@pytest.mark.parametrize(
    ("plant", "x0", "t_final", "loss"),
    [
        (DoublePendulumCart(Params(b0=0.3, b1=0.01, b2=0.02)), [0.0, 0.5, 2.0, -1.0, -2.5, 3.0], 8, 0.1),
        (
            CartPendulum(Params(b0=0.3, links=(Link(0.2, 0.4, 0.2, 0.003, 0.01),) * 3)),
            [0.0, 0.5, 2.0, -1.0, -2.5, 3.0, 1.0, 0.0],
            4,
            0.05,
        ),
    ],
)
def test_energy_never_increases_with_friction(plant, x0, t_final, loss):
    sol = solve_ivp(
        lambda t, x: plant.dynamics(x),
        (0, t_final),
        np.array(x0),
        method="DOP853",
        rtol=1e-11,
        atol=1e-11,
        t_eval=np.linspace(0, t_final, 100 * t_final + 1),
    )
    e = plant.energy(sol.y.T).total
    assert np.all(np.diff(e) <= 1e-9)
    assert e[-1] < e[0] - loss


@pytest.mark.parametrize("name", list(EQUILIBRIA))
@pytest.mark.parametrize(
    "params", [Params(), Params.preset("uniform-rods"), Params(b0=0.2, b1=0.01, b2=0.03, l1=0.2, J1=0.02)]
)
def test_linearize_matches_finite_differences(name, params):
    plant = DoublePendulumCart(params)
    lin = plant.linearize(name)
    assert isinstance(lin, LinearModel) and lin.equilibrium == name
    np.testing.assert_allclose(plant.dynamics(lin.x_eq), 0.0, atol=1e-12)
    a, b = fd_jacobian(plant, lin.x_eq, 0.0)
    scale = np.abs(lin.A).max()
    np.testing.assert_allclose(lin.A, a, rtol=1e-6, atol=1e-6 * scale)
    np.testing.assert_allclose(lin.B, b, rtol=1e-6, atol=1e-6 * np.abs(lin.B).max())


def test_linearize_at_arbitrary_state(rng):
    plant = DoublePendulumCart(Params(b0=0.1, b2=0.01))
    x = rng.uniform(-2, 2, 6)
    lin = plant.linearize(x, u_eq=3.0)
    a, b = fd_jacobian(plant, x, 3.0)
    np.testing.assert_allclose(lin.A, a, rtol=1e-6, atol=1e-6 * np.abs(a).max())
    np.testing.assert_allclose(lin.B, b, rtol=1e-6, atol=1e-9)


def test_equilibria_stability_pattern(paper_plant):
    """down-down is marginally stable (imaginary poles); the others have an unstable pole."""
    assert np.abs(paper_plant.linearize("down-down").poles().real).max() < 1e-9
    for name in ("upright", "up-down", "down-up"):
        assert paper_plant.linearize(name).poles().real.max() > 0.1


def _zero_or(lo, hi):
    return st.one_of(st.just(0.0), st.floats(lo, hi))


@given(
    st.floats(0.1, 5),
    st.floats(0.01, 2),
    st.floats(0.01, 2),
    st.floats(0.05, 1.5),
    _zero_or(0.01, 1.5),
    _zero_or(0.01, 1.5),
    _zero_or(1e-4, 0.1),
    _zero_or(1e-4, 0.1),
    st.floats(-np.pi, np.pi),
    st.floats(-np.pi, np.pi),
)
@settings(max_examples=200, deadline=None)
def test_mass_matrix_symmetric_positive_definite(M, m1, m2, L1, l1, l2, J1, J2, t1, t2):
    if (J1 == 0 and l1 == 0) or (J2 == 0 and l2 == 0):
        return
    plant = DoublePendulumCart(Params(M=M, m1=m1, m2=m2, L1=L1, l1=l1, l2=l2, J1=J1, J2=J2))
    mm = plant.mass_matrix([0.3, t1, t2])
    np.testing.assert_array_equal(mm, mm.T)
    assert np.linalg.eigvalsh(mm).min() > 0


def test_single_link_reduction_is_cart_pole():
    """m2 = J2 = b2 = 0 in the symbolic derivation leaves the classic cart-pole equations."""
    import sympy as sp

    from dipcontrol.model.symbolic import derive

    s = derive()
    P = s.params
    sub = {P["m2"]: 0, P["J2"]: 0, P["b2"]: 0}
    mm = s.mass_matrix.subs(sub)
    f = s.forcing.subs(sub)
    M, m, lc, J, g, b0, b1 = (P[k] for k in ("M", "m1", "l1", "J1", "g", "b0", "b1"))
    th, thd = s.q[1], s.qd[1]
    xdd, thdd = s.qdd[0], s.qdd[1]
    # Written out independently (e.g. Florian 2007 with the angle from upright):
    cart = (M + m) * xdd + m * lc * sp.cos(th) * thdd - m * lc * thd**2 * sp.sin(th) + b0 * s.qd[0] - s.u
    pole = (J + m * lc**2) * thdd + m * lc * sp.cos(th) * xdd - m * g * lc * sp.sin(th) + b1 * thd
    ours = mm[:2, :2] * sp.Matrix([xdd, thdd]) - f[:2, 0]
    assert sp.simplify(ours[0] - cart) == 0
    assert sp.simplify(ours[1] - pole) == 0
    assert all(mm[i, 2] == 0 for i in range(3))


def test_dynamics_vectorised_matches_rows(paper_plant, rng):
    xs = rng.uniform(-2, 2, (50, 6))
    us = rng.uniform(-10, 10, 50)
    batch = paper_plant.dynamics(xs, us)
    rows = np.array([paper_plant.dynamics(x, u) for x, u in zip(xs, us, strict=True)])
    np.testing.assert_allclose(batch, rows, rtol=1e-14)
    assert batch.shape == (50, 6) and batch.dtype == np.float64
    np.testing.assert_allclose(paper_plant.dynamics(xs, 2.0), paper_plant.dynamics(xs, np.full(50, 2.0)))


def test_dynamics_bad_shapes(paper_plant):
    with pytest.raises(DipcontrolError, match="shape"):
        paper_plant.dynamics(np.zeros(5))
    with pytest.raises(DipcontrolError, match="u must"):
        paper_plant.dynamics(np.zeros((4, 6)), np.zeros(3))
    with pytest.raises(DipcontrolError, match="unknown equilibrium"):
        paper_plant.linearize("sideways")


def test_positions_geometry(paper_plant, rng):
    xs = rng.uniform(-2, 2, (10, 6))
    pts = paper_plant.positions(xs)
    p = paper_plant.params
    np.testing.assert_allclose(pts["cart"], np.c_[xs[:, 0], np.zeros(10)])
    np.testing.assert_allclose(np.linalg.norm(pts["hinge2"] - pts["cart"], axis=1), p.L1)
    np.testing.assert_allclose(np.linalg.norm(pts["tip"] - pts["hinge2"], axis=1), p.L2)
    np.testing.assert_allclose(np.linalg.norm(pts["com2"] - pts["hinge2"], axis=1), p.l2)
    np.testing.assert_allclose(pts["com1"][:, 1], p.l1 * np.cos(xs[:, 2]))
    # potential energy from the drawn centres of mass
    v = p.g * (p.m1 * pts["com1"][:, 1] + p.m2 * pts["com2"][:, 1])
    np.testing.assert_allclose(paper_plant.energy(xs).potential, v, rtol=1e-12)
    assert paper_plant.positions(xs[0])["tip"].shape == (2,)


def test_kinetic_energy_is_quadratic_form_of_mass_matrix(paper_plant, rng):
    x = rng.uniform(-2, 2, 6)
    qd = x[[1, 3, 5]]
    mm = paper_plant.mass_matrix(x[[0, 2, 4]])
    assert paper_plant.energy(x).kinetic == pytest.approx(0.5 * qd @ mm @ qd, rel=1e-12)


def test_linear_model_controllability(paper_linear):
    assert paper_linear.is_controllable() and paper_linear.controllability_rank() == 6
    assert paper_linear.is_observable()
    assert 1 < paper_linear.controllability_condition() < 1e8
    ss = paper_linear.to_statespace()
    np.testing.assert_allclose(ss.A, paper_linear.A)


def test_upright_poles_from_mass_matrix_and_potential_hessian(paper_plant, paper_linear):
    """Independent of A: the frictionless linearisation is M q'' + H q = 0 with M the mass
    matrix at upright and H the Hessian of the potential energy (central differences), so the
    poles are +-sqrt of the eigenvalues of -M^-1 H."""
    h = 1e-4
    eye = np.eye(3)

    def potential(q):
        return float(paper_plant.energy([q[0], 0, q[1], 0, q[2], 0]).potential)

    H = np.array(
        [
            [
                (
                    potential(h * (eye[i] + eye[j]))
                    - potential(h * (eye[i] - eye[j]))
                    - potential(h * (eye[j] - eye[i]))
                    + potential(-h * (eye[i] + eye[j]))
                )
                / (4 * h * h)
                for j in range(3)
            ]
            for i in range(3)
        ]
    )
    M = paper_plant.mass_matrix([0.0, 0.0, 0.0])
    s2 = np.linalg.eigvals(-np.linalg.solve(M, H)).astype(complex)
    expected = np.concatenate([np.sqrt(s2), -np.sqrt(s2)])
    got = paper_linear.poles()

    def by_value(p):
        return p[np.lexsort((np.round(p.imag, 6), np.round(p.real, 6)))]

    np.testing.assert_allclose(by_value(got), by_value(expected), atol=1e-4)
    assert np.sum(np.abs(got) < 1e-6) == 2  # the free cart: a double pole at 0


def test_uncontrollable_model_is_reported():
    lin = LinearModel(
        A=np.diag([1.0, 2.0]), B=np.array([[1.0], [0.0]]), C=np.eye(2), D=np.zeros((2, 1)), x_eq=np.zeros(2)
    )
    assert not lin.is_controllable() and lin.controllability_rank() == 1


@pytest.mark.parametrize("backend", ["numpy", "casadi"])
def test_generated_module_is_current(backend):
    """Regenerate the NumPy and CasADi code from the Lagrangian: each must equal its committed module."""
    import sympy

    from dipcontrol.model import codegen

    target = codegen.TARGET if backend == "numpy" else codegen.CASADI_TARGET
    committed = target.read_text(encoding="utf-8")
    if f"Generated with SymPy {sympy.__version__}." not in committed:
        pytest.skip(f"generated with another SymPy than {sympy.__version__}: text may differ")
    assert codegen.generate_source(backend=backend) == committed


def test_generated_module_matches_fresh_lambdify(rng):
    """Independent of SymPy's printer: lambdify the derivation and compare numerically."""
    import sympy as sp

    from dipcontrol.model.symbolic import PARAM_NAMES, derive

    s = derive()
    syms = [s.params[n] for n in PARAM_NAMES] + list(s.state) + [s.u]
    rhs = sp.lambdify(syms, s.mass_matrix.LUsolve(s.forcing), "numpy")
    p = Params(b0=0.1, b1=0.02, b2=0.03, l1=0.3, J1=0.01)
    plant = DoublePendulumCart(p)
    for _ in range(5):
        x = rng.uniform(-2, 2, 6)
        u = rng.uniform(-5, 5)
        expect = np.asarray(rhs(*p.as_tuple(), *x, u), dtype=float).ravel()
        np.testing.assert_allclose(plant.dynamics(x, u)[[1, 3, 5]], expect, rtol=1e-10)


def test_import_does_not_load_sympy():
    code = (
        "import sys, numpy as np, dipcontrol; "
        "dipcontrol.DoublePendulumCart().dynamics(np.zeros((3, 6)), 1.0); "
        "dipcontrol.DoublePendulumCart().linearize(); "
        "print('sympy' in sys.modules, 'control' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
