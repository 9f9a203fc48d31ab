"""Tests of dipcontrol.tuning.linear_batch against SciPy, closed forms and ODE integration."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest
import scipy.linalg as sl
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from threadpoolctl import threadpool_limits

from dipcontrol.tuning.linear_batch import (
    care_batch,
    j_optim_terms,
    lqr_cost,
    lyapunov_batch,
    quadratic_integrals,
)

# The paper's linearised DIP (Habib & Ayankoso), state [x, xdot, th1, th1dot, th2, th2dot].
A_DIP = np.zeros((6, 6))
A_DIP[0, 1] = A_DIP[2, 3] = A_DIP[4, 5] = 1.0
A_DIP[1, 2], A_DIP[1, 4] = -10.3575, -0.1575
A_DIP[3, 2], A_DIP[3, 4] = 53.0796, -9.9235
A_DIP[5, 2], A_DIP[5, 4] = -34.0234, 36.2736
B_DIP = np.array([[0.0, 1.3820, 0.0, -2.9358, 0.0, -0.1531]]).T
Z0 = np.array([-0.1, 0.0, np.radians(5.0), 0.0, np.radians(5.0), 0.0])
E_PAPER = np.diag([1.0, 0.0, 1.0, 0.0, 1.0, 0.0])
Q_BOUNDS, R_BOUNDS = (1.0, 1e4), (1e-3, 10.0)


def _candidates(n_random: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal Q (n, 6) and R (n,): the 16 corners of the paper's bounds, then random ones."""
    rng = np.random.default_rng(seed)
    corners = np.array(list(itertools.product(Q_BOUNDS, Q_BOUNDS, Q_BOUNDS, R_BOUNDS)))
    q = 10.0 ** rng.uniform(0.0, 4.0, (n_random, 3))
    r = 10.0 ** rng.uniform(-3.0, 1.0, n_random)
    genes = np.vstack((corners, np.column_stack((q, r))))
    Q = np.ones((len(genes), 6))
    Q[:, [0, 2, 4]] = genes[:, :3]
    return Q, genes[:, 3]


def _scipy_lqr(A, B, Q, R) -> tuple[np.ndarray, np.ndarray]:
    with threadpool_limits(limits=1, user_api="blas"):  # 2-thread stalls: 15x slower loop
        S = sl.solve_continuous_are(A, B, Q, R)
    return S, np.linalg.solve(R, B.T @ S)


def _rel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Norm-wise relative difference over all but the first axis."""
    axes = tuple(range(1, a.ndim))
    return np.linalg.norm(a - b, axis=axes) / np.linalg.norm(b, axis=axes)


@pytest.fixture(scope="module")
def population():
    Q, R = _candidates(400, seed=7)
    ref = [_scipy_lqr(A_DIP, B_DIP, np.diag(q), np.array([[r]])) for q, r in zip(Q, R, strict=True)]
    S_ref = np.array([s for s, _ in ref])
    K_ref = np.array([k for _, k in ref])
    return Q, R, S_ref, K_ref, care_batch(A_DIP, B_DIP, Q, R)


@pytest.mark.slow
def test_gain_and_solution_match_scipy(population):
    _, R, S_ref, K_ref, care = population
    assert care.ok.all()
    assert care.K.shape == (len(R), 1, 6) and care.S.shape == (len(R), 6, 6)
    assert _rel(care.K, K_ref).max() < 1e-8
    assert _rel(care.S, S_ref).max() < 1e-8


def test_poles_are_the_scipy_closed_loop_poles(population):
    _, _, _, K_ref, care = population
    ref = np.linalg.eigvals(A_DIP - B_DIP @ K_ref)
    distance = np.abs(care.poles[:, :, None] - ref[:, None, :]).min(axis=2)
    assert (distance <= 1e-6 * np.abs(ref).max(axis=1, keepdims=True)).all()
    assert (np.diff(care.poles.real, axis=1) >= 0).all()


def test_solution_satisfies_care(population):
    Q, R, _, _, care = population
    S = care.S
    AtS = A_DIP.T @ S
    SGS = S @ B_DIP @ B_DIP.T @ S / R[:, None, None]
    Qm = Q[:, :, None] * np.eye(6)
    residual = AtS + AtS.transpose(0, 2, 1) - SGS + Qm
    scale = sum(np.linalg.norm(M, axis=(1, 2)) for M in (AtS, AtS, SGS, Qm))
    assert (np.linalg.norm(residual, axis=(1, 2)) / scale).max() < 1e-9
    np.testing.assert_array_equal(S, S.transpose(0, 2, 1))
    assert (np.linalg.eigvalsh(S)[:, 0] > 0).all()


def test_lqr_cost_equals_value_function(population):
    Q, R, S_ref, K_ref, _ = population
    cost = lqr_cost(A_DIP, B_DIP, K_ref, Q, R, Z0)
    value = np.einsum("i,bij,j->b", Z0, S_ref, Z0)
    assert (np.abs(cost - value) / value).max() < 1e-8


@pytest.mark.parametrize("r_layout", ["flat", "diagonal", "full"])
def test_integrator_closed_form(r_layout):
    q = np.array([1e-2, 1.0, 4.0, 1e4, 3.0])
    r = np.array([1.0, 1e-3, 9.0, 10.0, 0.5])
    R = {"flat": r, "diagonal": r[:, None], "full": r[:, None, None]}[r_layout]
    care = care_batch([[0.0]], [[1.0]], q[:, None], R)
    assert care.ok.all()
    np.testing.assert_allclose(care.S[:, 0, 0], np.sqrt(q * r), rtol=1e-13)
    np.testing.assert_allclose(care.K[:, 0, 0], np.sqrt(q / r), rtol=1e-13)
    np.testing.assert_allclose(care.poles[:, 0], -np.sqrt(q / r), rtol=1e-13)


def test_extreme_weights_are_solved_or_flagged():
    """Far outside the tuning bounds some rows fail; every row reported ok must be a solution."""
    rng = np.random.default_rng(2)
    Q = 10.0 ** rng.uniform(-12.0, 16.0, (500, 6))
    R = 10.0 ** rng.uniform(-12.0, 8.0, 500)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        care = care_batch(A_DIP, B_DIP, Q, R)
    assert care.ok.any() and not care.ok.all()
    S, r, Qm = care.S[care.ok], R[care.ok, None, None], (Q[:, :, None] * np.eye(6))[care.ok]
    SB = S @ B_DIP
    AtS = A_DIP.T @ S
    SGS = SB @ SB.transpose(0, 2, 1) / r
    residual = AtS + AtS.transpose(0, 2, 1) - SGS + Qm
    scale = sum(np.linalg.norm(M, axis=(1, 2)) for M in (AtS, AtS, SGS, Qm))
    assert (np.linalg.norm(residual, axis=(1, 2)) / scale).max() < 1e-9
    assert (np.linalg.eigvals(A_DIP - B_DIP @ care.K[care.ok]).real < 0).all()


def test_multi_input_full_weights_match_scipy():
    rng = np.random.default_rng(3)
    nx, nu, n = 4, 2, 40
    A = rng.normal(size=(nx, nx))
    B = rng.normal(size=(nx, nu))
    F = rng.normal(size=(n, nx, nx))
    Q = F @ F.transpose(0, 2, 1) + 0.1 * np.eye(nx)
    G = rng.normal(size=(n, nu, nu))
    R = G @ G.transpose(0, 2, 1) + 0.1 * np.eye(nu)
    care = care_batch(A, B, Q, R)
    K_ref = np.array([_scipy_lqr(A, B, q, r)[1] for q, r in zip(Q, R, strict=True)])
    assert care.ok.all()
    assert _rel(care.K, K_ref).max() < 1e-8


def _integrated_costs(Acl, K, R, Q, P, z0, horizon):
    """Augmented ODE: z, then ∫z'Pz, ∫t z'Pz, ∫u'Ru, ∫z'Qz + u'Ru (u = -K z)."""

    def rhs(t, y):
        z = y[:6]
        u = -K @ z
        zPz, uRu = z @ P @ z, u @ R @ u
        return np.concatenate((Acl @ z, [zPz, t * zPz, uRu, z @ Q @ z + uRu]))

    y0 = np.concatenate((z0, np.zeros(4)))
    sol = solve_ivp(rhs, (0.0, horizon), y0, method="DOP853", rtol=1e-12, atol=1e-14)
    assert sol.success
    return sol.y[6:, -1]


@pytest.mark.parametrize(
    "genes",
    [(1.0, 1.0, 1.0, 10.0), (1e4, 1e4, 1e4, 1e-3), (300.0, 20.0, 4000.0, 0.05)],
    ids=["slow-corner", "fast-corner", "interior"],
)
def test_integrals_match_ode(genes):
    q = np.array([genes[0], 1.0, genes[1], 1.0, genes[2], 1.0])
    R = np.array([[genes[3]]])
    _, K = _scipy_lqr(A_DIP, B_DIP, np.diag(q), R)
    Acl = A_DIP - B_DIP @ K
    horizon = 40.0 / np.abs(np.linalg.eigvals(Acl).real).min()
    i0, i1, effort, cost = _integrated_costs(Acl, K, R, np.diag(q), E_PAPER, Z0, horizon)

    got = quadratic_integrals(Acl[None], Z0, E_PAPER)
    terms = j_optim_terms(A_DIP, B_DIP, K[None], [genes[3]], Z0, E_PAPER)
    rtol = 1e-8
    np.testing.assert_allclose(got.i0, [i0], rtol=rtol)
    np.testing.assert_allclose(got.i1, [i1], rtol=rtol)
    np.testing.assert_allclose(terms.effort, [0.5 * effort], rtol=rtol)
    np.testing.assert_allclose(terms.itse, [i1], rtol=rtol)
    cost_closed_form = lqr_cost(A_DIP, B_DIP, K[None], q[None], [genes[3]], Z0)
    np.testing.assert_allclose(cost_closed_form, [cost], rtol=rtol)


def test_scalar_integrals_closed_form():
    a = np.array([-0.1, -1.0, -7.5, -300.0])
    p, z0 = 2.5, 0.3
    got = quadratic_integrals(a[:, None, None], [z0], [[p]])
    np.testing.assert_allclose(got.i0, p * z0**2 / (-2 * a), rtol=1e-14)
    np.testing.assert_allclose(got.i1, p * z0**2 / (4 * a**2), rtol=1e-14)


def _defective_matrices(rng: np.random.Generator, n: int) -> np.ndarray:
    """Stable 6x6 matrices with Jordan blocks of sizes 3, 2 and 1 (repeated poles)."""
    J = np.diag([-2.0, -2.0, -2.0, -0.5, -0.5, -3.0])
    J[0, 1] = J[1, 2] = J[3, 4] = 1.0
    T = np.eye(6) + 0.3 * rng.normal(size=(n, 6, 6))
    return T @ J @ np.linalg.inv(T)


def test_lyapunov_defective_matches_scipy():
    rng = np.random.default_rng(11)
    Acl = _defective_matrices(rng, 20)
    F = rng.normal(size=(20, 6, 6))
    P = F @ F.transpose(0, 2, 1)
    X = lyapunov_batch(Acl, P)
    X_ref = np.array([sl.solve_continuous_lyapunov(a.T, -p) for a, p in zip(Acl, P, strict=True)])
    assert _rel(X, X_ref).max() < 1e-10

    Y_ref = np.array([sl.solve_continuous_lyapunov(a.T, -x) for a, x in zip(Acl, X_ref, strict=True)])
    got = quadratic_integrals(Acl, Z0, P)
    np.testing.assert_allclose(got.i0, np.einsum("i,bij,j->b", Z0, X_ref, Z0), rtol=1e-10)
    np.testing.assert_allclose(got.i1, np.einsum("i,bij,j->b", Z0, Y_ref, Z0), rtol=1e-10)


@settings(max_examples=40, deadline=None)
@given(
    shift=st.floats(0.5, 20.0),
    seed=st.integers(0, 2**31 - 1),
)
def test_lyapunov_residual_vanishes(shift, seed):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(3, 6, 6))
    Acl = M - (np.abs(np.linalg.eigvals(M).real).max(axis=1) + shift)[:, None, None] * np.eye(6)
    P = rng.normal(size=(6, 6))
    P = P + P.T
    X = lyapunov_batch(Acl, P)
    residual = Acl.transpose(0, 2, 1) @ X + X @ Acl + P
    scale = 2 * np.linalg.norm(Acl, axis=(1, 2)) * np.linalg.norm(X, axis=(1, 2))
    assert (np.linalg.norm(residual, axis=(1, 2)) / scale).max() < 1e-13


@settings(max_examples=30, deadline=None)
@given(
    log_q=st.tuples(*[st.floats(0.0, 4.0)] * 3),
    log_r=st.floats(-3.0, 1.0),
    seed=st.integers(0, 2**31 - 1),
)
def test_lqr_gain_minimises_the_cost(log_q, log_r, seed):
    q = np.ones(6)
    q[[0, 2, 4]] = 10.0 ** np.array(log_q)
    r = np.array([10.0**log_r])
    care = care_batch(A_DIP, B_DIP, q[None], r)
    assert care.ok.all()
    # Perturbed gains of relative size 1e-3 (stay stabilising) must cost more.
    direction = np.random.default_rng(seed).normal(size=(8, 1, 6))
    K = care.K + 1e-3 * np.linalg.norm(care.K) * direction / np.linalg.norm(direction)
    costs = lqr_cost(A_DIP, B_DIP, K, np.tile(q, (8, 1)), np.repeat(r, 8), Z0)
    optimal = np.einsum("i,ij,j->", Z0, care.S[0], Z0)
    assert (costs >= optimal * (1 - 1e-12)).all()


def test_divergent_closed_loops_are_flagged():
    _, K = _scipy_lqr(A_DIP, B_DIP, np.eye(6), np.eye(1))
    K = np.stack((K, np.zeros((1, 6)), np.full((1, 6), np.nan)))
    Acl = np.concatenate((A_DIP - B_DIP @ K[:2], np.zeros((1, 6, 6))))
    got = quadratic_integrals(Acl, Z0, E_PAPER)
    assert np.isfinite(got.i0[0]) and np.isfinite(got.i1[0])
    assert np.isposinf(got.i0[1:]).all() and np.isposinf(got.i1[1:]).all()

    terms = j_optim_terms(A_DIP, B_DIP, K, np.ones(3), Z0, E_PAPER)
    cost = lqr_cost(A_DIP, B_DIP, K, np.ones((3, 6)), np.ones(3), Z0)
    for values in (terms.effort, terms.itse, cost):
        assert np.isfinite(values[0]) and np.isposinf(values[1]) and np.isnan(values[2])


def test_non_finite_weights_give_nan_not_a_number():
    _, K = _scipy_lqr(A_DIP, B_DIP, np.eye(6), np.eye(1))
    K = np.stack((K, K))
    P = np.stack((E_PAPER, np.full((6, 6), np.nan)))
    got = quadratic_integrals(A_DIP - B_DIP @ K, Z0, P)
    assert np.isfinite(got.i0[0]) and np.isnan(got.i0[1]) and np.isnan(got.i1[1])
    terms = j_optim_terms(A_DIP, B_DIP, K, [1.0, np.nan], Z0, E_PAPER)
    assert np.isfinite(terms.effort[0]) and np.isnan(terms.effort[1])
    assert np.isnan(lqr_cost(A_DIP, B_DIP, K, np.ones((2, 6)), [1.0, np.nan], Z0)[1])


def test_singular_lyapunov_gives_nan_row():
    Acl = np.stack((np.diag([1.0, -1.0, -2.0]), -np.eye(3) + np.triu(np.ones((3, 3)), 1)))
    X = lyapunov_batch(Acl, np.eye(3))
    assert np.isnan(X[0]).all()
    X_ref = sl.solve_continuous_lyapunov(Acl[1].T, -np.eye(3))
    np.testing.assert_allclose(X[1], X_ref, rtol=1e-13)


def _hamiltonian_axis_gap(q: np.ndarray, r: float) -> float:
    """Distance of the DIP Hamiltonian's spectrum from the imaginary axis, relative."""
    H = np.block([[A_DIP, -B_DIP @ B_DIP.T / r], [-np.diag(q), -A_DIP.T]])
    w = np.linalg.eigvals(H)
    return np.abs(w.real).min() / np.abs(w).max()


def test_bad_candidates_are_flagged_without_poisoning_the_batch():
    Q_good, R_good = _candidates(12, seed=5)
    cart_negative = np.array([-1.0, 1, 1, 1, 1, 1])  # indefinite, Hamiltonian axis poles
    cart_unweighted = np.array([0.0, 1, 1, 1, 1, 1])  # cart mode at 0 undetectable
    assert _hamiltonian_axis_gap(cart_negative, 1.0) < 1e-12
    assert _hamiltonian_axis_gap(cart_unweighted, 1.0) < 1e-12
    bad = [
        (np.ones(6), 0.0),
        (np.ones(6), -1.0),
        (np.ones(6), np.nan),
        (np.r_[np.nan, np.ones(5)], 1.0),
        (np.r_[np.inf, np.ones(5)], 1.0),
        (cart_negative, 1.0),
        (cart_unweighted, 1.0),
    ]
    Q = np.vstack((Q_good, [q for q, _ in bad]))
    R = np.concatenate((R_good, [r for _, r in bad]))
    order = np.random.default_rng(0).permutation(len(R))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        care = care_batch(A_DIP, B_DIP, Q[order], R[order])
    is_good = order < len(R_good)
    np.testing.assert_array_equal(care.ok, is_good)
    for field in (care.S, care.K, care.poles):
        assert np.isnan(field[~is_good]).all() and np.isfinite(field[is_good]).all()
    pairs = zip(Q[order][is_good], R[order][is_good], strict=True)
    K_ref = np.array([_scipy_lqr(A_DIP, B_DIP, np.diag(q), np.array([[r]]))[1] for q, r in pairs])
    assert _rel(care.K[is_good], K_ref).max() < 1e-8


def test_indefinite_but_well_posed_q_is_solved():
    q = np.array([1.0, 1, -100, 1, 1, 1])
    assert _hamiltonian_axis_gap(q, 1.0) > 1e-3
    care = care_batch(A_DIP, B_DIP, q[None], [1.0])
    _, K_ref = _scipy_lqr(A_DIP, B_DIP, np.diag(q), np.eye(1))
    assert care.ok.all()
    assert _rel(care.K, K_ref[None]).max() < 1e-8


def test_given_poles_give_the_same_terms(population):
    """j_optim_terms with CareBatch's poles gives the values it computes without them."""
    _, R, _, _, care = population
    plain = j_optim_terms(A_DIP, B_DIP, care.K, R, Z0, E_PAPER)
    given = j_optim_terms(A_DIP, B_DIP, care.K, R, Z0, E_PAPER, poles=care.poles)
    for got, ref in zip(given, plain, strict=True):
        np.testing.assert_array_equal(got, ref)
    unstable = j_optim_terms(A_DIP, B_DIP, care.K[:3], R[:3], Z0, E_PAPER, poles=-care.poles[:3])
    assert np.isinf(unstable.effort).all() and np.isinf(unstable.itse).all()


def test_closed_loop_poles_are_the_hamiltonian_ones_and_hurwitz(population):
    """The reported poles are those of the final A - B K to rounding, all certified stable."""
    _, _, _, _, care = population
    own = np.sort(np.linalg.eigvals(A_DIP - B_DIP @ care.K), axis=1)
    scale = np.abs(own).max(axis=1, keepdims=True)
    assert (np.abs(care.poles - own) <= 1e-8 * scale).all()
    assert (own.real < 0).all()


GOOD_Q, GOOD_R = np.ones((2, 6)), np.ones(2)


@pytest.mark.parametrize(
    "call",
    [
        lambda: care_batch(np.zeros((6, 5)), B_DIP, GOOD_Q, GOOD_R),
        lambda: care_batch(A_DIP, B_DIP.ravel(), GOOD_Q, GOOD_R),
        lambda: care_batch(A_DIP, B_DIP[:5], GOOD_Q, GOOD_R),
        lambda: care_batch(A_DIP, B_DIP, np.ones(6), GOOD_R),
        lambda: care_batch(A_DIP, B_DIP, np.ones((2, 5)), GOOD_R),
        lambda: care_batch(A_DIP, B_DIP, GOOD_Q, np.ones(3)),
        lambda: care_batch(A_DIP, np.hstack((B_DIP, B_DIP)), GOOD_Q, GOOD_R),
        lambda: care_batch(np.full((6, 6), np.nan), B_DIP, GOOD_Q, GOOD_R),
        lambda: lyapunov_batch(-np.eye(6), np.eye(6)),
        lambda: quadratic_integrals(-np.eye(6)[None], np.zeros(5), np.eye(6)),
        lambda: quadratic_integrals(-np.eye(6)[None], Z0, np.eye(5)),
        lambda: j_optim_terms(A_DIP, B_DIP, np.zeros((2, 6)), GOOD_R, Z0, E_PAPER),
        lambda: j_optim_terms(A_DIP, B_DIP, np.zeros((2, 1, 6)), GOOD_R, Z0, E_PAPER, poles=np.ones(6)),
        lambda: lqr_cost(A_DIP, B_DIP, np.zeros((2, 1, 6)), np.ones((3, 6)), GOOD_R, Z0),
    ],
)
def test_malformed_calls_raise_one_line(call):
    with pytest.raises(ValueError) as info:
        call()
    assert "\n" not in str(info.value)
