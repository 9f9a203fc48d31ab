"""LQR, DLQR and pole placement against SciPy, python-control and analytic cases."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg

from dipcontrol import LinearModel
from dipcontrol.control.presets import CONTROLLER_PRESETS, PAPER_POLES, controller_preset
from dipcontrol.control.state_feedback import DLQR, LQR, PolePlacement, StateFeedback
from dipcontrol.errors import DesignError


def _lin(A, B) -> LinearModel:
    A, B = np.atleast_2d(A), np.atleast_2d(B)
    n = A.shape[0]
    return LinearModel(A=A, B=B, C=np.eye(n), D=np.zeros((n, B.shape[1])), x_eq=np.zeros(n))


def test_integrator_analytic():
    """dx/dt = u with cost q x^2 + r u^2: S = sqrt(q r), K = sqrt(q / r)."""
    for q, r in [(1.0, 1.0), (4.0, 0.25), (1e4, 1e-3)]:
        c = LQR(_lin([[0.0]], [[1.0]]), [[q]], [[r]])
        assert c.S[0, 0] == pytest.approx(np.sqrt(q * r), rel=1e-12)
        assert c.K[0, 0] == pytest.approx(np.sqrt(q / r), rel=1e-12)
        assert c.poles[0].real == pytest.approx(-np.sqrt(q / r), rel=1e-12)


def test_lqr_matches_python_control_on_random_systems(rng):
    for _ in range(20):
        n = 6
        A = rng.normal(size=(n, n))
        B = rng.normal(size=(n, 1))
        Q = np.diag(rng.uniform(0.1, 10, n))
        R = np.array([[rng.uniform(0.01, 10)]])
        c = LQR(_lin(A, B), Q, R)
        K_ref, _S_ref, _ = control.lqr(A, B, Q, R)
        np.testing.assert_allclose(c.K, K_ref, rtol=1e-8)
        S_scipy = scipy.linalg.solve_continuous_are(A, B, Q, R)
        np.testing.assert_allclose(c.S, S_scipy, rtol=1e-10)
        residual = A.T @ c.S + c.S @ A - c.S @ B @ np.linalg.solve(R, B.T) @ c.S + Q
        assert np.abs(residual).max() < 1e-9 * np.abs(c.S).max()
        assert c.poles.real.max() < 0
        assert c.K.shape == (1, n)


def test_lqr_on_paper_model(paper_linear):
    c = controller_preset("report", paper_linear)
    K_ref, _, E = control.lqr(paper_linear.A, paper_linear.B, np.diag([10, 1, 100, 50, 1000, 1000]), 0.01)
    np.testing.assert_allclose(c.K, K_ref, rtol=1e-8)
    np.testing.assert_allclose(np.sort_complex(c.poles), np.sort_complex(E), rtol=1e-8)


def test_dlqr_matches_python_control(paper_linear):
    dt = 0.01
    c = DLQR(paper_linear, np.eye(6), 1.0, dt)
    Ad, Bd = paper_linear.discretize(dt)
    sysd = control.c2d(paper_linear.to_statespace(), dt, method="zoh")
    np.testing.assert_allclose(Ad, sysd.A, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Bd, sysd.B, rtol=1e-10, atol=1e-12)
    K_ref, _, _ = control.dlqr(sysd.A, sysd.B, np.eye(6), 1.0)
    np.testing.assert_allclose(c.K, K_ref, rtol=1e-7)
    assert np.abs(c.poles).max() < 1 and c.sample_time == dt


def test_pole_placement_paper_repeated_poles(paper_linear):
    c = PolePlacement(paper_linear, PAPER_POLES)
    want = np.poly(PAPER_POLES).real
    got = np.poly(paper_linear.A - paper_linear.B @ c.K).real
    assert np.abs(got - want).max() <= 1e-6 * np.abs(want).max()
    # a 4-fold pole is only determined to about eps^(1/4) as an eigenvalue
    assert np.abs(np.sort_complex(c.poles) - np.sort_complex(np.array(PAPER_POLES))).max() < 1e-2
    # Ackermann's formula written out: K = [0 ... 0 1] Ctrb^-1 phi(A)
    A, B = paper_linear.A, paper_linear.B
    ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(6)])
    phi = sum(cf * np.linalg.matrix_power(A, 6 - k) for k, cf in enumerate(want))
    K_ref = np.linalg.solve(ctrb.T, np.eye(6)[:, -1]) @ phi
    np.testing.assert_allclose(c.K[0], K_ref, rtol=1e-8)


@pytest.mark.parametrize("method", ["acker", "place"])
def test_pole_placement_distinct_poles(paper_linear, method):
    poles = [-2, -3, -4 + 1j, -4 - 1j, -5, -6]
    c = PolePlacement(paper_linear, poles, method=method)
    np.testing.assert_allclose(np.sort_complex(c.poles), np.sort_complex(np.array(poles, complex)), rtol=1e-6)


def test_place_refuses_repeated_poles(paper_linear):
    with pytest.raises(DesignError, match="acker"):
        PolePlacement(paper_linear, PAPER_POLES, method="place")


@pytest.mark.parametrize(
    ("Q", "R", "match"),
    [
        (np.diag([1, 1, 1, 1, 1, -1.0]), 1.0, "Q is not positive semidefinite"),
        (np.triu(np.ones((6, 6))), 1.0, "Q is not symmetric"),
        (np.eye(6), 0.0, "R is not positive definite"),
        (np.eye(6), -1.0, "R is not positive definite"),
        (np.eye(5), 1.0, "Q must be a 6x6"),
        (np.eye(6), [[1.0, 0.0]], "R must be a 1x1"),
        (np.full(6, np.nan), 1.0, "NaN"),
        (np.zeros(6), 1.0, "not detectable"),
    ],
)
def test_bad_weights(paper_linear, Q, R, match):
    with pytest.raises(DesignError, match=match) as info:
        LQR(paper_linear, Q, R)
    assert "\n" not in str(info.value)


def test_not_stabilisable():
    lin = _lin(np.diag([1.0, 2.0]), [[1.0], [0.0]])
    with pytest.raises(DesignError, match="not stabilisable"):
        LQR(lin, np.eye(2), 1.0)
    with pytest.raises(DesignError, match="not controllable"):
        PolePlacement(lin, [-1, -2])


def test_bad_poles(paper_linear):
    with pytest.raises(DesignError, match="exactly 6"):
        PolePlacement(paper_linear, [-1, -2])
    with pytest.raises(DesignError, match="conjugate"):
        PolePlacement(paper_linear, [-1 + 1j, -2, -3, -4, -5, -6])
    with pytest.raises(DesignError, match="unknown pole-placement method"):
        PolePlacement(paper_linear, [-1, -2, -3, -4, -5, -6], method="magic")
    with pytest.raises(DesignError, match="dt must be > 0"):
        DLQR(paper_linear, np.eye(6), 1.0, 0.0)


def test_feedback_law_and_setpoint(paper_linear, rng):
    c = controller_preset("paper-q2", paper_linear)
    x = rng.normal(size=(5, 6))
    np.testing.assert_allclose(c(0.0, x), -x @ c.K[0])
    ref = np.array([0.1, 0, 0, 0, 0, 0])
    d = c.with_setpoint(ref)
    assert d.S is c.S and isinstance(d, LQR)
    assert d(0.0, ref) == 0.0
    assert d(0.0, np.zeros(6)) == pytest.approx(c.K[0, 0] * 0.1)
    with pytest.raises(DesignError):
        c.with_setpoint([1.0, 2.0])
    assert isinstance(c.K, np.ndarray) and not c.K.flags.writeable


def test_all_presets_design_and_stabilise_linear_model(paper_linear):
    for name in CONTROLLER_PRESETS:
        c = controller_preset(name, paper_linear)
        assert c.name == name and c.closed_loop_poles(paper_linear).real.max() < 0


def test_state_feedback_validation():
    with pytest.raises(DesignError, match="K must be"):
        StateFeedback(K=[[np.nan] * 6])
    with pytest.raises(DesignError, match="sample_time"):
        StateFeedback(K=np.zeros(6), sample_time=0.0)


@pytest.mark.parametrize("name", ["zoh", "psd_sqrt", "unreached_unstable_modes", "format_modes"])
def test_the_moved_helpers_still_import_from_state_feedback_with_a_warning(paper_linear, name):
    """The previous release's home of the linear-algebra helpers warns and gives the same values."""
    from dipcontrol.control import state_feedback
    from dipcontrol.model import linear

    with pytest.warns(DeprecationWarning, match=f"state_feedback.{name} is deprecated"):
        old = getattr(state_feedback, name)
    A, B = paper_linear.A, paper_linear.B
    if name == "zoh":
        for got, want in zip(old(A, B, 0.01), paper_linear.discretize(0.01), strict=True):
            np.testing.assert_array_equal(got, want)
    elif name == "psd_sqrt":
        np.testing.assert_array_equal(old(np.diag([4.0, 9.0])), linear.psd_sqrt(np.diag([4.0, 9.0])))
    elif name == "unreached_unstable_modes":
        assert old(A, B, stacked_rows=False, continuous=True) == []
    else:
        assert old([1 + 2j, 0.5]) == "1+2j, 0.5"
