"""Kalman filters and LQG against closed forms, python-control, SciPy quadrature and Monte Carlo."""

from __future__ import annotations

import dataclasses
import json

import control
import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import quad_vec, solve_ivp
from scipy.optimize import linear_sum_assignment

from dipcontrol import LinearModel
from dipcontrol.control.contract import Controller
from dipcontrol.control.state_feedback import DLQR, LQR, StateFeedback
from dipcontrol.errors import DesignError
from dipcontrol.estimation.kalman import (
    DiscreteKalmanFilter,
    KalmanFilter,
    _stable_poles,
    process_noise_covariance,
)
from dipcontrol.estimation.output_feedback import LQG

# encoder-like measurement noise (m^2, rad^2) and process noise on the accelerations
V_DIP = np.array([1e-6, 1e-5, 1e-5])
W_DIP = np.array([1e-6, 1e-3, 1e-6, 1e-2, 1e-6, 1e-2])  # continuous intensity, state^2 / s
W_STEP = np.array([1e-8, 1e-5, 1e-8, 1e-4, 1e-8, 1e-4])  # per 10 ms step, state^2
Q_REPORT, R_REPORT = np.diag([10, 1, 100, 50, 1000, 1000]), 0.01
DT = 0.01
REF = np.array([0.1, 0, 0, 0, 0, 0])


def _model(A, B, C) -> LinearModel:
    A, B, C = np.atleast_2d(A), np.atleast_2d(B), np.atleast_2d(C)
    return LinearModel(A=A, B=B, C=C, D=np.zeros((C.shape[0], B.shape[1])), x_eq=np.zeros(A.shape[0]))


def _random_system(rng, n=6, p=3):
    """A generic (hence observable) system, rank-2 PSD W, positive definite V."""
    G, H = rng.normal(size=(n, 2)), rng.normal(size=(p, p))
    return (
        _model(rng.normal(size=(n, n)), rng.normal(size=(n, 1)), rng.normal(size=(p, n))),
        G @ G.T,
        H @ H.T + 0.1 * np.eye(p),
    )


def _riccati_residual(terms) -> float:
    """Largest entry of the sum of the terms, relative to the largest entry of any term."""
    return np.abs(sum(terms)).max() / max(np.abs(t).max() for t in terms)


def _assert_same_eigenvalues(got, want, rtol):
    """Optimal one-to-one matching of two spectra; each pair within rtol of the wanted value."""
    dist = np.abs(np.asarray(got)[:, None] - np.asarray(want)[None, :])
    rows, cols = linear_sum_assignment(dist)
    assert len(rows) == len(want) == len(got)
    assert np.all(dist[rows, cols] <= rtol * np.abs(np.asarray(want)[cols]))


# ---------------------------------------------------------------- closed forms


def test_kalman_bucy_integrator_analytic():
    """dx/dt = w, y = x + v: P = sqrt(W V), L = sqrt(W / V), pole -sqrt(W / V)."""
    for w, v in [(1.0, 1.0), (4.0, 0.25), (1e-6, 1e-2)]:
        kf = KalmanFilter(_model([[0.0]], [[1.0]], [[1.0]]), [[w]], [[v]])
        assert kf.P[0, 0] == pytest.approx(np.sqrt(w * v), rel=1e-12)
        assert kf.L[0, 0] == pytest.approx(np.sqrt(w / v), rel=1e-12)
        assert kf.poles[0].real == pytest.approx(-np.sqrt(w / v), rel=1e-12)


def test_discrete_random_walk_analytic():
    """x[k+1] = x[k] + w, y = x + v: P^2 = W (P + V), M = P / (P + V), Z = P V / (P + V)."""
    for w, v in [(1.0, 1.0), (4.0, 0.25), (1e-6, 1e-2)]:
        kf = DiscreteKalmanFilter(_model([[0.0]], [[1.0]], [[1.0]]), [[w]], [[v]], dt=0.1)
        p = (w + np.sqrt(w * w + 4 * w * v)) / 2
        assert kf.P[0, 0] == pytest.approx(p, rel=1e-12)
        assert kf.M[0, 0] == pytest.approx(p / (p + v), rel=1e-12)
        assert kf.L[0, 0] == pytest.approx(p / (p + v), rel=1e-12)  # Ad = 1
        assert kf.Z[0, 0] == pytest.approx(p * v / (p + v), rel=1e-12)


def test_van_loan_matches_quadrature(paper_linear):
    A, dt = paper_linear.A, DT
    Wc = np.diag(W_DIP)
    want, _ = quad_vec(
        lambda s: scipy.linalg.expm(A * s) @ Wc @ scipy.linalg.expm(A.T * s),
        0.0,
        dt,
        epsabs=1e-16,
        epsrel=1e-12,
    )
    got = process_noise_covariance(A, W_DIP, dt)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())
    assert np.all(np.linalg.eigvalsh(got) > 0)  # noise on the velocities reaches every state


# ---------------------------------------------------------------- python-control and Riccati


def _check_continuous(kf, A, C, W, V):
    L_ref, P_ref, E_ref = control.lqe(A, np.eye(len(A)), C, W, V)
    np.testing.assert_allclose(kf.L, L_ref, rtol=1e-8, atol=1e-12 * np.abs(L_ref).max())
    np.testing.assert_allclose(kf.P, P_ref, rtol=1e-8, atol=1e-12 * np.abs(P_ref).max())
    _assert_same_eigenvalues(kf.poles, E_ref, 1e-8)
    P = kf.P
    assert _riccati_residual([A @ P, P @ A.T, -P @ C.T @ np.linalg.solve(V, C @ P), W]) < 1e-9
    assert kf.poles.real.max() < 0 and kf.L.shape == (len(A), len(C))


def test_kalman_matches_lqe_on_dip(paper_linear):
    kf = KalmanFilter(paper_linear, W_DIP, V_DIP)
    _check_continuous(kf, paper_linear.A, paper_linear.C, np.diag(W_DIP), np.diag(V_DIP))


def test_kalman_matches_lqe_on_random_systems(rng):
    for _ in range(10):
        model, W, V = _random_system(rng)
        _check_continuous(KalmanFilter(model, W, V), model.A, model.C, W, V)


def _check_discrete(kf, Ad, C, W, V):
    """python-control's dlqe returns the PREDICTOR gain A P C' (C P C' + V)^-1, P a priori."""
    L_ref, P_ref, E_ref = control.dlqe(Ad, np.eye(len(Ad)), C, W, V)
    M_ref = P_ref @ C.T @ np.linalg.inv(C @ P_ref @ C.T + V)
    np.testing.assert_allclose(Ad @ M_ref, L_ref, rtol=1e-9, atol=1e-12 * np.abs(L_ref).max())
    for got, want in ((kf.L, L_ref), (kf.P, P_ref), (kf.M, M_ref), (kf.Z, P_ref - M_ref @ C @ P_ref)):
        np.testing.assert_allclose(got, want, rtol=5e-8, atol=1e-12 * np.abs(want).max())  # two DARE solvers
    _assert_same_eigenvalues(kf.poles, E_ref, 1e-8)
    P = kf.P
    gain_term = Ad @ P @ C.T @ np.linalg.solve(C @ P @ C.T + V, C @ P @ Ad.T)
    assert _riccati_residual([Ad @ P @ Ad.T, -P, -gain_term, W]) < 1e-9
    assert np.abs(kf.poles).max() < 1


def test_discrete_matches_dlqe_on_dip(paper_linear):
    for dt in (DT, 0.002):
        kf = DiscreteKalmanFilter(paper_linear, W_STEP, V_DIP, dt)
        Ad, _Bd = paper_linear.discretize(dt)
        sysd = control.c2d(paper_linear.to_statespace(), dt, method="zoh")
        np.testing.assert_allclose(kf.Ad, sysd.A, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(kf.Bd, sysd.B, rtol=1e-10, atol=1e-12)
        _check_discrete(kf, Ad, paper_linear.C, np.diag(W_STEP), np.diag(V_DIP))
        assert kf.sample_time == dt


def test_discrete_matches_dlqe_on_random_systems(rng):
    for _ in range(10):
        model, W, V = _random_system(rng)
        kf = DiscreteKalmanFilter(model, W, V, 0.1)
        _check_discrete(kf, model.discretize(0.1)[0], model.C, W, V)


# ---------------------------------------------------------------- LQG and separation


def test_separation_continuous(paper_linear):
    A, B, C = paper_linear.A, paper_linear.B, paper_linear.C
    lqg = LQG(LQR(paper_linear, Q_REPORT, R_REPORT), KalmanFilter(paper_linear, W_DIP, V_DIP))
    K, _, E_ctrl = control.lqr(A, B, Q_REPORT, R_REPORT)
    L, _, E_est = control.lqe(A, np.eye(6), C, np.diag(W_DIP), np.diag(V_DIP))
    want = np.block([[A, -B @ K], [L @ C, A - B @ K - L @ C]])
    np.testing.assert_allclose(lqg.closed_loop_matrix(), want, rtol=1e-8, atol=1e-8)
    _assert_same_eigenvalues(lqg.poles, np.concatenate([E_ctrl, E_est]), 1e-8)


def test_separation_discrete(paper_linear):
    lqg = LQG(
        DLQR(paper_linear, Q_REPORT, R_REPORT, DT), DiscreteKalmanFilter(paper_linear, W_STEP, V_DIP, DT)
    )
    Ad, Bd = paper_linear.discretize(DT)
    _, _, E_ctrl = control.dlqr(Ad, Bd, Q_REPORT, R_REPORT)
    _, _, E_est = control.dlqe(Ad, np.eye(6), paper_linear.C, np.diag(W_STEP), np.diag(V_DIP))
    _assert_same_eigenvalues(lqg.poles, np.concatenate([E_ctrl, E_est]), 1e-8)


def test_continuous_lqg_ode_matches_matrix_exponential(paper_linear):
    """[x, xhat] integrated with estimator_rhs and control vs expm of the matrix from control."""
    A, B, C = paper_linear.A, paper_linear.B, paper_linear.C
    lqg = LQG(LQR(paper_linear, Q_REPORT, R_REPORT), KalmanFilter(paper_linear, W_DIP, V_DIP)).with_setpoint(
        REF
    )
    K, _, _ = control.lqr(A, B, Q_REPORT, R_REPORT)
    L, _, _ = control.lqe(A, np.eye(6), C, np.diag(W_DIP), np.diag(V_DIP))
    acl = np.block([[A, -B @ K], [L @ C, A - B @ K - L @ C]])

    def rhs(t, z):
        x, xhat = z[:6], z[6:]
        u = lqg(0.0, xhat)
        return np.concatenate([paper_linear.dynamics(x, u), lqg.estimator.estimator_rhs(xhat, u, C @ x)])

    z0 = np.array([0.0, 0, 0.05, 0, -0.03, 0, 0, 0, 0, 0, 0, 0])  # xhat(0) = 0 != x(0)
    ts = np.linspace(0, 2, 21)
    sol = solve_ivp(rhs, (0, 2), z0, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=ts)
    dev0 = z0 - np.tile(REF, 2)
    exact = np.array([scipy.linalg.expm(acl * t) @ dev0 for t in ts]) + np.tile(REF, 2)
    np.testing.assert_allclose(sol.y.T, exact, atol=1e-9)


def _discrete_lqg(paper_linear):
    return LQG(
        DLQR(paper_linear, Q_REPORT, R_REPORT, DT), DiscreteKalmanFilter(paper_linear, W_STEP, V_DIP, DT)
    ).with_setpoint(REF)


def _run_loop(lqg, Ad, Bd, C, x0, xhat0, n_steps, w=None, v=None):
    """The plain sampled loop: y = C x + v, update, u on the update, x+ = Ad x + Bd u + w."""
    x, xp = np.array(x0, float), np.array(xhat0, float)
    xs, preds, filts = [], [], []
    for k in range(n_steps):
        y = C @ x + (0 if v is None else v[k])
        xf = lqg.estimator.update(xp, y)
        u = lqg(0.0, xf)
        xs.append(x)
        preds.append(xp)
        filts.append(xf)
        x = Ad @ (x - REF) + REF + Bd[:, 0] * u + (0 if w is None else w[k])
        xp = lqg.estimator.predict(xf, u)
    return np.array(xs), np.array(preds), np.array(filts)


def test_discrete_lqg_equals_dlqr_without_noise(paper_linear):
    lqg = _discrete_lqg(paper_linear)
    Ad, Bd = paper_linear.discretize(DT)
    K, _, _ = control.dlqr(Ad, Bd, Q_REPORT, R_REPORT)
    x0 = np.array([0.0, 0, 0.05, 0, -0.03, 0])
    xs, _, _ = _run_loop(lqg, Ad, Bd, paper_linear.C, x0, x0, 500)
    dev = [x0 - REF]
    for _ in range(499):
        dev.append((Ad - Bd @ K) @ dev[-1])
    np.testing.assert_allclose(xs - REF, np.array(dev), rtol=0, atol=1e-10 * np.abs(x0).max())


def test_discrete_estimation_error_decays_at_estimator_rate(paper_linear):
    lqg = _discrete_lqg(paper_linear)
    Ad, Bd, C = *paper_linear.discretize(DT), paper_linear.C
    L, _, E = control.dlqe(Ad, np.eye(6), C, np.diag(W_STEP), np.diag(V_DIP))
    x0, e0 = np.array([0.0, 0, 0.05, 0, -0.03, 0]), np.array([0.02, 0.1, -0.01, 0.3, 0.01, -0.2])
    n = 150  # 0.878^150 ~ 3e-9: the error stays well above round-off
    xs, preds, _ = _run_loop(lqg, Ad, Bd, C, x0, x0 - e0, n)
    err = xs - preds
    # the a-priori error obeys e[k+1] = (Ad - L C) e[k], whatever the control does
    want = [e0]
    for _ in range(n - 1):
        want.append((Ad - L @ C) @ want[-1])
    np.testing.assert_allclose(err, np.array(want), rtol=0, atol=1e-10 * np.abs(e0).max())
    norms = np.linalg.norm(err, axis=1)
    rate = (norms[130] / norms[30]) ** (1 / 100)  # after the fast modes have gone
    assert rate == pytest.approx(np.abs(E).max(), rel=0.02)
    assert norms[-1] < 1e-7 * norms[0]
    # the 12x12 closed-loop matrix reproduces the same loop
    z = [np.concatenate([x0, x0 - e0]) - np.tile(REF, 2)]
    for _ in range(n - 1):
        z.append(lqg.closed_loop_matrix() @ z[-1])
    np.testing.assert_allclose(np.array(z) + np.tile(REF, 2), np.hstack([xs, preds]), rtol=0, atol=1e-10)


def test_monte_carlo_covariances_match_the_filter(paper_linear):
    """Sample covariances of the a-priori / a-posteriori errors over 30,000 noisy steps.

    The a-posteriori error is a stationary Gaussian AR(1) process e[k+1] = F e[k] + noise with
    F = (I - M C) Ad and autocovariance F^j Z at lag j, so the sample variance of entry i over N
    steps has standard error sigma_i = sqrt(2/N sum_j (F^j Z)_ii^2), j over all integers
    (Bartlett). The 10 % tolerance is asserted to be at least 4 sigma_i for every entry; with
    filter poles of |z| ~ 0.88 the errors decorrelate in a few steps, sigma_i ~ 2 %.
    """
    rng = np.random.default_rng(20240611)
    lqg = _discrete_lqg(paper_linear)
    Ad, Bd, C = *paper_linear.discretize(DT), paper_linear.C
    W, V = np.diag(W_STEP), np.diag(V_DIP)
    _, P_ref, _ = control.dlqe(Ad, np.eye(6), C, W, V)
    M_ref = P_ref @ C.T @ np.linalg.inv(C @ P_ref @ C.T + V)
    Z_ref = P_ref - M_ref @ C @ P_ref
    burn, n = 500, 30_000
    w = rng.multivariate_normal(np.zeros(6), W, size=burn + n)
    v = rng.multivariate_normal(np.zeros(3), V, size=burn + n)
    xs, preds, filts = _run_loop(lqg, Ad, Bd, C, REF, REF, burn + n, w, v)
    F = (np.eye(6) - M_ref @ C) @ Ad
    for cov, errors, G in ((Z_ref, xs - filts, F), (P_ref, xs - preds, Ad - Ad @ M_ref @ C)):
        lag_cov = [cov]
        while np.abs(lag_cov[-1]).max() > 1e-6 * np.abs(cov).max():
            lag_cov.append(G @ lag_cov[-1])
        gamma = np.array([np.diag(g) for g in lag_cov])
        sigma = np.sqrt(2 / n * (2 * (gamma**2).sum(axis=0) - gamma[0] ** 2)) / np.diag(cov)
        assert np.all(4 * sigma <= 0.10)
        e = errors[burn:]
        sample = e.T @ e / n  # the errors have zero mean: no mean is subtracted
        np.testing.assert_allclose(np.diag(sample), np.diag(cov), rtol=0.10)
    np.testing.assert_allclose(lqg.estimator.Z, Z_ref, rtol=1e-8, atol=1e-14)


# ---------------------------------------------------------------- API


def test_batched_calls_match_single_calls(paper_linear, rng):
    lqg_c = LQG(LQR(paper_linear, Q_REPORT, R_REPORT), KalmanFilter(paper_linear, W_DIP, V_DIP))
    lqg_d = _discrete_lqg(paper_linear)
    xh, u, y = rng.normal(size=(5, 6)), rng.normal(size=5), rng.normal(size=(5, 3))
    for batched, single in (
        (
            lqg_c.estimator.estimator_rhs(xh, u, y),
            [lqg_c.estimator.estimator_rhs(a, b, c) for a, b, c in zip(xh, u, y, strict=True)],
        ),
        (lqg_d.estimator.update(xh, y), [lqg_d.estimator.update(a, c) for a, c in zip(xh, y, strict=True)]),
        (lqg_d.estimator.predict(xh, u), [lqg_d.estimator.predict(a, b) for a, b in zip(xh, u, strict=True)]),
        (lqg_d(0.0, xh), [lqg_d(0.0, a) for a in xh]),
    ):
        np.testing.assert_allclose(batched, np.array(single), rtol=1e-14, atol=1e-14)
    A, B, L = paper_linear.A, paper_linear.B, lqg_c.estimator.L
    want = xh[0] @ A.T + u[0] * B[:, 0] + L @ (y[0] - paper_linear.C @ xh[0])
    np.testing.assert_allclose(lqg_c.estimator.estimator_rhs(xh[0], u[0], y[0]), want, rtol=1e-12)


def test_describe_frozen_and_setpoint(paper_linear):
    lqg = _discrete_lqg(paper_linear)
    d = json.loads(json.dumps(lqg.describe()))
    assert d["type"] == "lqg" and d["controller"] == "dlqr" and d["estimator"] == "discrete-kalman"
    np.testing.assert_array_equal(d["K"], lqg.K[0])
    np.testing.assert_array_equal(d["L"], lqg.estimator.L)
    np.testing.assert_array_equal(d["M"], lqg.estimator.M)
    np.testing.assert_array_equal(d["W"], np.diag(W_STEP))
    np.testing.assert_array_equal(d["V"], np.diag(V_DIP))
    assert d["x_ref"] == REF.tolist() and d["sample_time"] == DT
    with pytest.raises(dataclasses.FrozenInstanceError):
        lqg.name = "other"
    with pytest.raises(ValueError):
        lqg.estimator.P[0, 0] = 1.0
    moved = lqg.with_setpoint(np.zeros(6))
    assert moved.estimator is lqg.estimator and np.array_equal(lqg.x_ref, REF)
    assert moved(0.0, np.zeros(6)) == 0.0 and lqg(0.0, REF) == 0.0
    # the contract's output-feedback case: it carries its estimator and its design weights
    assert isinstance(lqg, Controller) and lqg.estimator is not None
    assert lqg.weights[0] is lqg.controller.Q and lqg.weights[1] == lqg.controller.R[0, 0]


def _flat_model(**changes):
    """A = diag(1, -1): the unstable first state, measured by C = [1, 0] unless changed."""
    base = {
        "A": np.diag([1.0, -1.0]),
        "B": np.array([[1.0], [1.0]]),
        "C": np.array([[1.0, 0]]),
        "D": np.zeros((1, 1)),
        "x_eq": np.zeros(2),
    }
    return LinearModel(**{**base, **changes})


BAD = [
    (lambda m: KalmanFilter(m, [-1e-3, 1, 1, 1, 1, 1], V_DIP), "W is not positive semidefinite"),
    (lambda m: KalmanFilter(m, W_DIP, [[1, 2, 0], [2, 1, 0], [0, 0, 1]]), "V is not positive definite"),
    (lambda m: KalmanFilter(m, W_DIP, [1e-6, 0.0, 1e-6]), "V is not positive definite"),
    (lambda m: KalmanFilter(m, W_DIP, [1e-6, -1e-6, 1e-6]), "V is not positive definite"),
    (lambda m: KalmanFilter(m, W_DIP[:5], V_DIP), "W must be a 6x6 matrix"),
    (lambda m: KalmanFilter(m, W_DIP, np.eye(2)), "V must be a 3x3 matrix"),
    (lambda m: KalmanFilter(m, np.triu(np.ones((6, 6))), V_DIP), "W is not symmetric"),
    (lambda m: KalmanFilter(m, W_DIP, [np.nan, 1, 1]), "V contains NaN"),
    (lambda m: DiscreteKalmanFilter(m, W_STEP, V_DIP, 0.0), "dt must be > 0"),
    (lambda m: DiscreteKalmanFilter(m, W_STEP, V_DIP, -0.01), "dt must be > 0"),
    (lambda m: DiscreteKalmanFilter(m, W_STEP, V_DIP, float("nan")), "dt must be > 0"),
    (lambda m: DiscreteKalmanFilter(m, W_STEP, V_DIP, "0.01"), "dt must be > 0"),
    (lambda m: process_noise_covariance(m.A, W_DIP, -1.0), "dt must be > 0"),
    (lambda m: process_noise_covariance(m.A, -np.eye(6), DT), "W is not positive semidefinite"),
    (lambda m: KalmanFilter(_flat_model(C=np.array([[0.0, 1]])), [1, 1], [1]), "not detectable"),
    (lambda m: KalmanFilter(_flat_model(), [0, 1], [1]), "not stabilisable"),
    (lambda m: DiscreteKalmanFilter(_flat_model(), [0, 1], [1], 0.1), "not stabilisable"),
    (lambda m: KalmanFilter(m, 1e-24 * W_STEP, V_DIP), "too small against V|ill-conditioned"),
    (lambda m: KalmanFilter(_flat_model(D=np.ones((1, 1))), [1, 1], [1]), "nonzero D"),
    (lambda m: LQG(LQR(m, Q_REPORT, R_REPORT), DiscreteKalmanFilter(m, W_STEP, V_DIP, DT)), "samples every"),
    (
        lambda m: LQG(DLQR(m, Q_REPORT, R_REPORT, DT), DiscreteKalmanFilter(m, W_STEP, V_DIP, 0.02)),
        "samples every",
    ),
    (lambda m: LQG(lambda t, x: 0.0, KalmanFilter(m, W_DIP, V_DIP)), "must be a StateFeedback"),
    (lambda m: LQG(LQR(m, Q_REPORT, R_REPORT), "kalman"), "estimator must be"),
    (
        lambda m: LQG(StateFeedback(K=np.ones((1, 2)), x_ref=np.zeros(2)), KalmanFilter(m, W_DIP, V_DIP)),
        "has shape",
    ),
    (lambda m: LQG(StateFeedback(K=np.ones((1, 6)), u_eq=1.0), KalmanFilter(m, W_DIP, V_DIP)), "u_eq"),
]


@pytest.mark.parametrize(("build", "match"), BAD)
def test_bad_input_is_one_line_design_error(paper_linear, build, match):
    with pytest.raises(DesignError, match=match) as info:
        build(paper_linear)
    assert "\n" not in str(info.value)


def test_unstable_solver_output_is_refused():
    """The last guard: a P passing the residual test but not stabilising (seen at W/V ~ 1e-28)."""
    with pytest.raises(DesignError, match="filter is not stable"):
        _stable_poles(np.diag([1e-7, -1.0]), continuous=True)
    with pytest.raises(DesignError, match="filter is not stable"):
        _stable_poles(np.diag([1.0, 0.5]), continuous=False)
    np.testing.assert_array_equal(_stable_poles(np.diag([0.5, -0.9]), False), [-0.9, 0.5])


def test_gain_depends_only_on_the_noise_ratio(paper_linear):
    """Scaling W and V together scales P and leaves L: tiny covariances are not taken for zero."""
    for make in (
        lambda W, V: KalmanFilter(paper_linear, W, V),
        lambda W, V: DiscreteKalmanFilter(paper_linear, W, V, DT),
    ):
        ref = make(W_DIP, V_DIP)
        # 1e-14: W^1/2 ~ 1e-8 against entries of A ~ 50, below a 1e-9 relative rank tolerance
        for s in (1e-14, 1e-6, 1e6):
            scaled = make(s * W_DIP, s * V_DIP)
            np.testing.assert_allclose(scaled.L, ref.L, rtol=1e-8)
            np.testing.assert_allclose(scaled.P, s * ref.P, rtol=1e-8)
