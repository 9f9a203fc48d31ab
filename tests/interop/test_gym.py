"""Gymnasium: dipcontrol's env passes check_env, and a dipcontrol DLQR balances Gymnasium's own."""

from __future__ import annotations

import importlib.util
import math
import warnings

import numpy as np
import pytest
from _helpers import ROOT

from dipcontrol import DoublePendulumCart, Params, RigEffects, simulate
from dipcontrol.control.state_feedback import DLQR
from dipcontrol.errors import ConfigError

gym = pytest.importorskip("gymnasium", reason="the gym extra is not installed")
#: The tests of the MuJoCo adapter; the rest run with Gymnasium alone.
needs_mujoco = pytest.mark.skipif(
    importlib.util.find_spec("mujoco") is None, reason="the mujoco extra is not installed"
)

from gymnasium.utils.env_checker import check_env  # noqa: E402

from dipcontrol.interop.gym import (  # noqa: E402
    ENV_ID,
    ControllerPolicy,
    DoublePendulumCartEnv,
    InvertedDoublePendulumAdapter,
    StateObservation,
)

EXAMPLE = ROOT / "examples" / "gym_balance.py"


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"observation": "output", "rig": RigEffects(noise_std=(1e-3, 1e-3, 1e-3))},
        {"render_mode": "rgb_array", "preset": "uniform-rods"},
    ],
)
def test_check_env_passes(kwargs):
    env = gym.make(ENV_ID, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # advice about unbounded / unnormalised boxes
        check_env(env.unwrapped)
    assert env.spec.max_episode_steps == 1000


def test_seeded_resets_are_reproducible():
    for kwargs in ({}, {"observation": "output", "rig": RigEffects(noise_std=(1e-2, 1e-2, 1e-2))}):
        env = gym.make(ENV_ID, **kwargs)
        first, _ = env.reset(seed=7)
        again, _ = env.reset(seed=7)
        other, _ = env.reset(seed=8)
        assert np.array_equal(first, again) and not np.array_equal(first, other)
        steps = []
        for _ in range(2):
            env.reset(seed=7)
            steps.append(np.array([env.step(np.array([1.5], np.float32))[0] for _ in range(5)]))
        assert np.array_equal(*steps)


def test_module_prefix_registers_the_env():
    env = gym.make("dipcontrol.interop.gym:" + ENV_ID, preset="uniform-rods")
    assert env.unwrapped.params == Params.preset("uniform-rods")


def test_steps_are_the_plant_under_a_zero_order_hold():
    """The env's steps equal dipcontrol.simulate of the same DLQR (DOP853, zero-order hold)."""
    dt = 0.02
    env = DoublePendulumCartEnv(dt=dt, u_max=50.0)
    ctrl = DLQR(DoublePendulumCart(Params()).linearize(), [10, 1, 100, 1, 100, 1], 0.01, dt)
    x0 = [0.05, 0, 0.05, 0, -0.03, 0]
    obs, _ = env.reset(options={"x0": x0})
    policy = ControllerPolicy(ctrl, StateObservation(u_max=50.0), dt)
    states = [obs]
    for _ in range(100):
        obs, *_ = env.step(policy(obs))
        states.append(obs)
    ref = simulate(DoublePendulumCart(Params()), ctrl, x0, 2.0, dt_out=dt, u_max=50.0)
    assert np.abs(np.array(states) - ref.x).max() < 1e-7


def test_termination_and_reward_terms():
    env = DoublePendulumCartEnv(u_max=10.0, dt=0.05)
    env.reset(options={"x0": [0, 0, 0.3, 0, 0.3, 0]})
    Q = np.diag([1.0, 0.1, 10.0, 0.1, 10.0, 0.1])  # the documented defaults
    for _ in range(200):
        obs, reward, terminated, truncated, info = env.step(np.array([0.0], np.float32))
        cost = 0.05 * (obs @ Q @ obs)
        assert reward == pytest.approx((0.0 if terminated else 1.0) - cost, rel=1e-12)
        assert info["control_cost"] == 0.0 and not truncated
        if terminated:
            break
    assert terminated and info["status"] == "fell" and max(abs(obs[2]), abs(obs[4])) > math.pi / 2
    env.reset(options={"x0": [0.95, 3.0, 0, 0, 0, 0]})
    *_, terminated, _, info = env.step(np.array([10.0], np.float32))
    assert terminated and info["status"] == "left_track"
    for effect in ({"delay": 0.01}, {"force_noise_std": 0.5}, {"pushes": ((0.1, 0.2, 0, 1.0),)}):
        with pytest.raises(ConfigError, match="sensor effects only"):
            DoublePendulumCartEnv(rig=RigEffects(**effect))
    with pytest.raises(ConfigError, match=r"designed for a 0\.01 s period"):
        ControllerPolicy(DLQR(DoublePendulumCart().linearize(), [1] * 6, 1, 0.01), StateObservation(), 0.02)


def test_a_link_exactly_at_the_fall_angle_has_fallen_as_in_simulate():
    """The env's verdict is sim.outcome.classify's: ``|theta| >= fall_angle (1 - 1e-9)`` has
    fallen (until 0.1 the env needed ``> fall_angle``, so a link exactly at it went on)."""
    x0 = {"x0": [0, 0, 0.3, 0, 0.3, 0]}
    probe = DoublePendulumCartEnv(dt=0.05)
    probe.reset(options=x0)
    obs, *_ = probe.step(np.array([0.0], np.float32))
    edge = max(abs(obs[2]), abs(obs[4]))  # where the links are after one step
    for fall_angle, fallen in ((edge, True), (edge * (1 + 2e-9), False)):
        env = DoublePendulumCartEnv(dt=0.05, fall_angle=fall_angle)
        env.reset(options=x0)
        again, _, terminated, _, info = env.step(np.array([0.0], np.float32))
        assert np.array_equal(again, obs)
        assert terminated is fallen and (info.get("status") == "fell") is fallen


def test_render_draws_the_plant():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.array([2.0], np.float32))
    frame = env.render()
    assert frame.shape == (288, 512, 3) and frame.dtype == np.uint8
    # the links are drawn in matplotlib's tab:blue and tab:orange
    for colour in ((31, 119, 180), (255, 127, 14)):
        assert (np.abs(frame.astype(int) - colour).sum(axis=-1) < 30).sum() > 50
    assert DoublePendulumCartEnv().render() is None


def test_a_dipcontrol_dlqr_balances_its_own_env():
    env = gym.make(ENV_ID, dt=0.02, u_max=30.0)
    lin = DoublePendulumCart(Params()).linearize()
    policy = ControllerPolicy(DLQR(lin, [10, 1, 100, 1, 100, 1], 0.01, 0.02), StateObservation(30.0), 0.02)
    obs, _ = env.reset(seed=0)
    for steps in range(1, 1001):  # noqa: B007
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        if terminated or truncated:
            break
    assert steps == 1000 and truncated and not terminated
    assert np.abs(obs).max() < 1e-3


@needs_mujoco
def test_adapter_reads_the_state_mujoco_holds():
    env = gym.make("InvertedDoublePendulum-v5")
    adapter = InvertedDoublePendulumAdapter.from_env(env)
    assert adapter.dt == 0.05 and adapter.layout.force_per_ctrl == 500.0
    obs, _ = env.reset(seed=3)
    for _ in range(3):
        obs, *_ = env.step(np.array([0.05], np.float32))
    data = env.unwrapped.data
    x, th1, rel = data.qpos
    v, w1, w_rel = data.qvel
    assert np.allclose(adapter.state(obs), [x, v, th1, w1, th1 + rel, w1 + w_rel], atol=1e-12)
    assert adapter.action(250.0)[0] == pytest.approx(0.5) and adapter.action(1e4)[0] == 1.0


@pytest.mark.slow
@needs_mujoco
def test_dlqr_from_params_from_model_balances_gymnasium_inverted_double_pendulum():
    spec = importlib.util.spec_from_file_location("gym_example", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    results = example.run(seeds=20)
    assert [r["steps"] for r in results] == [1000] * 20
    assert not any(r["terminated"] for r in results)
    assert max(r["peak_force"] for r in results) < 500  # never at the motor's limit
