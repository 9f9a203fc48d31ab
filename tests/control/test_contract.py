"""The controller contract: every controller gives its closed-loop poles and its batch law."""

from __future__ import annotations

import numpy as np
import pytest

from dipcontrol.analysis.robustness import batch_law
from dipcontrol.control import DLQR, LQR, OpenLoop, PolePlacement, StateFeedback, TimeVaryingFeedback
from dipcontrol.control.contract import Controller, require_controller
from dipcontrol.errors import ConfigError
from dipcontrol.estimation import LQG, KalmanFilter

Q, R = [10, 1, 100, 50, 1000, 1000], 0.01
W, V = np.full(6, 1e-4), np.array([1e-6, 1e-5, 1e-5])


def _eig(matrix):
    eig = np.linalg.eigvals(matrix)
    return np.sort_complex(eig)


def test_state_feedback_poles_are_those_of_a_minus_bk(paper_linear):
    A, B = paper_linear.A, paper_linear.B
    lqr = LQR(paper_linear, Q, R)
    gain = StateFeedback(lqr.K)
    np.testing.assert_allclose(np.sort_complex(lqr.closed_loop_poles(paper_linear)), _eig(A - B @ lqr.K))
    np.testing.assert_allclose(np.sort_complex(gain.closed_loop_poles(paper_linear)), _eig(A - B @ lqr.K))
    poles = PolePlacement(paper_linear, [-1, -2, -3, -4, -5, -6], method="place")
    np.testing.assert_allclose(
        poles.closed_loop_poles(paper_linear).real, [-6, -5, -4, -3, -2, -1], atol=1e-6
    )


def test_sampled_designs_give_z_plane_poles(paper_linear):
    dlqr = DLQR(paper_linear, Q, R, 0.01)
    np.testing.assert_allclose(
        np.sort_complex(dlqr.closed_loop_poles(paper_linear)), _eig(dlqr.Ad - dlqr.Bd @ dlqr.K)
    )
    assert np.abs(dlqr.closed_loop_poles(paper_linear)).max() < 1


def test_lqg_poles_are_the_regulator_and_the_filter_together(paper_linear):
    """The separation principle: eig(A - B K) and eig(A - L C), an independent check."""
    lqr = LQR(paper_linear, Q, R)
    kf = KalmanFilter(paper_linear, W, V)
    lqg = LQG(lqr, kf)
    A, B, C = paper_linear.A, paper_linear.B, paper_linear.C
    expected = np.sort_complex(np.concatenate([_eig(A - B @ lqr.K), _eig(A - kf.L @ C)]))
    got = np.sort_complex(lqg.closed_loop_poles(paper_linear))
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-8)


def test_time_varying_and_open_loop_poles(paper_linear):
    A, B = paper_linear.A, paper_linear.B
    lqr = LQR(paper_linear, Q, R)
    tvf = TimeVaryingFeedback.from_state_feedback(lqr)
    np.testing.assert_allclose(np.sort_complex(tvf.closed_loop_poles(paper_linear)), _eig(A - B @ lqr.K))
    np.testing.assert_allclose(np.sort_complex(OpenLoop().closed_loop_poles(paper_linear)), _eig(A))


def test_linear_law_is_what_the_batch_runs(paper_linear):
    lqr = LQR(paper_linear, Q, R, x_ref=[0.1, 0, 0, 0, 0, 0])
    law = batch_law(lqr)
    np.testing.assert_array_equal(law.K, lqr.K[0])
    np.testing.assert_array_equal(law.x_ref, [0.1, 0, 0, 0, 0, 0])
    assert law.u_eq == 0.0 and law.feedback is None
    tvf = TimeVaryingFeedback.from_state_feedback(lqr)
    law = batch_law(tvf)
    assert law.feedback is tvf and law.K is None
    lqg = LQG(lqr, KalmanFilter(paper_linear, W, V))
    for ctrl in (lqg, OpenLoop()):
        assert ctrl.linear_law() is None
        with pytest.raises(ConfigError, match="state-feedback law"):
            batch_law(ctrl)


def test_every_controller_follows_the_contract(paper_linear):
    lqr = LQR(paper_linear, Q, R)
    for ctrl in (lqr, StateFeedback(lqr.K), TimeVaryingFeedback.from_state_feedback(lqr), OpenLoop()):
        assert require_controller(ctrl) is ctrl
        assert isinstance(ctrl, Controller)


def test_require_controller_says_what_is_wrong_in_one_line():
    with pytest.raises(ConfigError) as err:
        require_controller(lambda t, x: 0.0, "wrap it in OpenLoop")
    msg = str(err.value)
    assert "\n" not in msg and "function does not follow the controller contract" in msg
    assert msg.endswith("wrap it in OpenLoop")
