"""The rig loop: sampling, noise, quantisation, delay and actuator lag, each checked on its own."""

from __future__ import annotations

import numpy as np
import pytest

from dipcontrol.control.presets import PAPER_X0, controller_preset
from dipcontrol.control.state_feedback import StateFeedback
from dipcontrol.errors import ConfigError
from dipcontrol.sim import simulate
from dipcontrol.sim.rig import RigEffects

REF = np.array([0.1, 0, 0, 0, 0, 0])


def test_sampling_only_equals_fixed_step_rk4(paper_plant, paper_linear):
    """Ts = dt and no other effect: the rig loop is RK4 with the force held per step."""
    c = controller_preset("paper-poles", paper_linear, x_ref=REF)
    rig = simulate(paper_plant, c, PAPER_X0, 2.0, effects=RigEffects(sample_time=1e-3))
    rk4 = simulate(paper_plant, c, PAPER_X0, 2.0, method="rk4", dt=1e-3)
    np.testing.assert_allclose(rig.x, rk4.x, rtol=1e-12, atol=1e-13)
    assert rig.integrals["itse"] == pytest.approx(rk4.integrals["itse"], rel=1e-10)


def test_zero_order_hold_at_the_sample_time(paper_plant, paper_linear):
    c = controller_preset("paper-poles", paper_linear, x_ref=REF)
    traj = simulate(paper_plant, c, PAPER_X0, 1.0, dt_out=0.001, effects=RigEffects(sample_time=0.01))
    u = traj.u[:100].reshape(10, 10)  # 10 outputs per 10 ms sample
    np.testing.assert_allclose(u, u[:, :1] * np.ones((1, 10)), rtol=0, atol=0)
    assert not np.allclose(u[0, 0], u[1, 0])


def test_delay_shifts_the_command(paper_plant, paper_linear):
    c = controller_preset("paper-poles", paper_linear, x_ref=REF)
    fast = simulate(paper_plant, c, PAPER_X0, 0.2, dt_out=0.001, effects=RigEffects(sample_time=1e-3))
    late = simulate(
        paper_plant, c, PAPER_X0, 0.2, dt_out=0.001, effects=RigEffects(sample_time=1e-3, delay=0.005)
    )
    assert np.all(late.u[:5] == 0.0)  # nothing has arrived yet
    assert late.u[5] == pytest.approx(fast.u[0], rel=1e-12)  # the first command, 5 ms late


def test_actuator_lag_is_first_order(paper_plant):
    push = StateFeedback(K=np.zeros((1, 6)), u_eq=1.0, name="constant 1 N")
    tau = 0.02
    traj = simulate(
        paper_plant,
        push,
        np.zeros(6),
        0.1,
        dt_out=0.001,
        fall_angle=None,
        effects=RigEffects(sample_time=1e-3, actuator_tau=tau),
    )
    np.testing.assert_allclose(traj.u, 1 - np.exp(-traj.t / tau), atol=1e-9)


def test_quantisation_and_noise_measurements():
    rng = np.random.default_rng(0)
    eff = RigEffects(counts_per_rev=1000, cart_resolution=1e-3)
    y = eff.measure(np.array([0.12345, 0, 0.01, 0, -0.02, 0]), rng)
    assert y[0] == pytest.approx(0.123)
    q = 2 * np.pi / 1000
    np.testing.assert_allclose(y[1:] / q, np.round(y[1:] / q), atol=1e-9)
    noisy = RigEffects(noise_std=(0.01, 0.02, 0.03))
    samples = np.array([noisy.measure(np.zeros(6), rng) for _ in range(20000)])
    np.testing.assert_allclose(samples.std(axis=0), [0.01, 0.02, 0.03], rtol=0.03)


def test_noise_is_seeded(paper_plant, paper_linear):
    c = controller_preset("paper-poles", paper_linear, x_ref=REF)

    def run(seed):
        eff = RigEffects(sample_time=2e-3, noise_std=(1e-4, 5e-4, 5e-4), seed=seed)
        return simulate(paper_plant, c, PAPER_X0, 1.0, effects=eff).x

    np.testing.assert_array_equal(run(1), run(1))
    assert not np.array_equal(run(1), run(2))


def test_too_much_delay_makes_it_fall(paper_plant, paper_linear):
    c = controller_preset("paper-poles", paper_linear, x_ref=REF)
    traj = simulate(paper_plant, c, PAPER_X0, 3.0, effects=RigEffects(delay=0.03))
    assert traj.status == "fell"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sample_time": 0.0}, "sample_time must be > 0"),
        ({"noise_std": (-1e-3, 0, 0)}, "noise_std"),
        ({"counts_per_rev": 0}, "counts_per_rev"),
        ({"delay": -0.1}, "delay must be >= 0"),
        ({"actuator_tau": float("nan")}, "actuator_tau"),
    ],
)
def test_bad_effects(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        RigEffects(**kwargs)


def test_delay_longer_than_horizon(paper_plant, paper_linear):
    c = controller_preset("paper-poles", paper_linear)
    with pytest.raises(ConfigError, match="not shorter than the horizon"):
        simulate(paper_plant, c, PAPER_X0, 0.5, effects=RigEffects(delay=1.0))


def _lqg(lin, dt, W=1e-6, V=(1e-8, 1e-6, 1e-6)):
    from dipcontrol.control.state_feedback import DLQR
    from dipcontrol.estimation.kalman import DiscreteKalmanFilter
    from dipcontrol.estimation.output_feedback import LQG

    sf = DLQR(lin, [1e4, 1, 1, 1, 1, 1], 1.0, dt, x_ref=REF)
    return LQG(sf, DiscreteKalmanFilter(lin, np.full(6, W), V, dt))


def test_lqg_without_noise_equals_its_state_feedback(paper_linear):
    """On the linear plant, no noise, exact initial estimate: the estimate is the state."""
    lqg = _lqg(paper_linear, 0.01)
    a = simulate(paper_linear, lqg, PAPER_X0, 3.0)
    b = simulate(paper_linear, lqg.controller, PAPER_X0, 3.0, effects=RigEffects(sample_time=0.01))
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)
    np.testing.assert_allclose(a.x_est[:-1], a.x[:-1], atol=1e-8)  # x_est[i]: estimate used for u[i]


def test_lqg_with_noise_on_the_nonlinear_plant(paper_plant, paper_linear):
    """Sensor noise: LQG filters it; finite differences of noisy angles do not."""
    eff = RigEffects(sample_time=0.005, noise_std=(1e-4, 1e-3, 1e-3), seed=3)
    lqg = _lqg(paper_linear, 0.005)
    est = simulate(paper_plant, lqg, PAPER_X0, 5.0, effects=eff)
    raw = simulate(paper_plant, lqg.controller, PAPER_X0, 5.0, effects=eff)
    assert est.status == "stabilized"
    assert np.abs(est.u).max() < np.abs(raw.u).max() / 2
    err = np.abs(est.x_est - est.x)[len(est.t) // 2 :, [0, 2, 4]].max(axis=0)
    assert np.all(err < [1e-3, 5e-3, 5e-3])


def test_lqg_sample_time_mismatch(paper_plant, paper_linear):
    with pytest.raises(ConfigError, match="design it for the loop's sample time"):
        simulate(paper_plant, _lqg(paper_linear, 0.01), PAPER_X0, 1.0, effects=RigEffects(sample_time=0.005))


def test_linear_plant_sampled_loop_equals_exact_discretisation(paper_linear):
    """Closed form: on the linear plant a 10 ms ZOH loop is x+ = (Ad - Bd K) x exactly."""
    from dipcontrol.control.state_feedback import DLQR

    c = DLQR(paper_linear, [1e4, 1, 1, 1, 1, 1], 1.0, 0.01, x_ref=REF)
    traj = simulate(paper_linear, c, PAPER_X0, 1.0, dt_out=0.01, effects=RigEffects(sample_time=0.01))
    Ad, Bd = paper_linear.discretize(0.01)
    z = PAPER_X0 - REF
    for k in range(101):
        np.testing.assert_allclose(traj.x[k], z + REF, atol=1e-9)
        z = (Ad - Bd @ c.K) @ z


def test_controller_period_must_match_the_loop(paper_plant, paper_linear):
    from dipcontrol.control.state_feedback import DLQR

    c = DLQR(paper_linear, np.eye(6), 1.0, 0.01)
    with pytest.raises(ConfigError, match="same sample time"):
        simulate(paper_plant, c, PAPER_X0, 1.0, effects=RigEffects(sample_time=0.005))
    with pytest.raises(ConfigError, match="delay"):
        RigEffects(delay=True)


def test_the_velocity_estimate_is_a_difference_through_a_first_order_low_pass():
    """Hand values: the difference (1 - 0) / 0.1 = 10; with tau = dt the filter moves half way
    from the previous estimate 2 to it (a = dt / (tau + dt) = 1/2); tau = 0 is the difference."""
    from dipcontrol.sim.rig import velocity_estimate

    assert velocity_estimate(2.0, 1.0, 0.0, 0.1, 0.0) == 10.0
    assert velocity_estimate(2.0, 1.0, 0.0, 0.1, 0.1) == pytest.approx(6.0, rel=1e-15)
    y, prev = np.array([1.0, 0.5]), np.array([0.0, 0.0])
    np.testing.assert_allclose(velocity_estimate(np.zeros(2), y, prev, 0.1, 0.3), [2.5, 1.25], rtol=1e-15)


def test_a_cart_push_is_the_same_plant_input_as_that_force_commanded(paper_plant):
    """Pulses on at the samples in [t_on, t_off) (2 ms samples: 0.1 to 0.148 s), held over each:
    on the cart the same motion as a commanded schedule of that force on those samples; the push
    is not in the effort; a link torque moves the plant too."""
    from dipcontrol.control.time_varying import OpenLoop

    def run(law, pushes=()):
        effects = RigEffects(sample_time=2e-3, pushes=pushes)
        return simulate(
            paper_plant,
            law,
            PAPER_X0,
            0.3,
            effects=effects,
            dt=1e-3,
            dt_out=1e-3,
            fall_angle=None,
            method="rk4",
        )

    pushed = run(OpenLoop(), ((0.1, 0.15, 0, 2.0),))
    commanded = run(OpenLoop(lambda t: 2.0 if 0.1 - 1e-12 <= t < 0.15 else 0.0, sample_time=2e-3))
    np.testing.assert_allclose(pushed.x, commanded.x, rtol=0, atol=1e-13)
    assert pushed.integrals["effort"] == 0.0 and commanded.integrals["effort"] > 0.0
    torque = run(OpenLoop(), ((0.1, 0.15, 2, 0.05),))
    quiet = run(OpenLoop())
    assert np.abs(torque.x[-1] - quiet.x[-1]).max() > 1e-4
    with pytest.raises(ConfigError, match="pushes must be"):
        RigEffects(pushes=((0.2, 0.1, 0, 1.0),))
    with pytest.raises(ConfigError, match="response must be > 0"):
        RigEffects(response=0.0)


def test_a_rig_table_is_the_effects_value():
    """A scenario's [rig] table gives every field of RigEffects, the new ones too; to_dict leaves
    the effects that are off out, so that an old table round-trips unchanged."""
    from dipcontrol.io.scenario import rig_from_dict

    table = {"sample_time": 0.002, "force_noise_std": 0.5, "response": 0.4, "velocity_tau": 0.01}
    rig = rig_from_dict({**table, "pushes": [[0.1, 0.2, 0, 1.0]]})
    assert rig == RigEffects(**table, pushes=((0.1, 0.2, 0, 1.0),))
    assert RigEffects(sample_time=0.002).to_dict() == {
        "sample_time": 0.002,
        "delay": 0.0,
        "actuator_tau": 0.0,
        "seed": 0,
    }
