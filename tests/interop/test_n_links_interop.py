"""MuJoCo and Gymnasium for N links: models read back, the engine, the environment, InvertedPendulum.

Expected values come from MuJoCo (``mj_forward``'s ``qacc``), from Gymnasium's own episodes and
from closed-form capsule geometry, never from dipcontrol's reading of the model.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from _helpers import ROOT, random_params, random_states, rel_close
from hypothesis import given, settings
from hypothesis import strategies as st

from dipcontrol import Params
from dipcontrol.errors import ConfigError
from dipcontrol.model.chain import CartPendulum
from dipcontrol.model.params import Link

mujoco = pytest.importorskip("mujoco", reason="the mujoco extra is not installed")
gymnasium = pytest.importorskip("gymnasium", reason="the gym extra is not installed")

from dipcontrol.interop.mujoco import load_model, model_layout, params_from_model, to_mjcf  # noqa: E402

ASSETS = Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets"
SINGLE_XML = ASSETS / "inverted_pendulum.xml"
RHO = 1000.0  # MuJoCo's default geom density, kg/m^3


def compiled(params: Params, **kwargs) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(to_mjcf(params, **kwargs))


def capsule_mass(radius: float, half_length: float) -> float:
    return RHO * (math.pi * radius**2 * 2 * half_length + 4 / 3 * math.pi * radius**3)


def capsule_inertia(radius: float, half_length: float) -> float:
    """A solid capsule about a transverse axis through its centre: cylinder + two hemispheres."""
    r, a = radius, half_length
    m_cyl, m_hemi = RHO * math.pi * r**2 * 2 * a, RHO * 2 / 3 * math.pi * r**3
    return m_cyl * (r**2 / 4 + (2 * a) ** 2 / 12) + 2 * m_hemi * (83 / 320 * r**2 + (a + 3 * r / 8) ** 2)


# ------------------------------------------------------------------ params_from_model for N links
_link = st.builds(
    lambda m, L, f, j, b: Link(m=m, L=L, l=f * L, J=j * m * L**2, b=b),
    st.floats(0.01, 5.0),
    st.floats(0.05, 2.0),
    st.floats(0.0, 1.5),
    st.floats(1e-4, 0.5),
    st.floats(0.0, 1.0),
)
chains = st.builds(
    lambda M, g, b0, links: Params(M=M, g=g, b0=b0, links=tuple(links)),
    st.floats(0.05, 10.0),
    st.floats(1.0, 20.0),
    st.floats(0.0, 2.0),
    st.lists(_link, min_size=1, max_size=4),
)


@settings(max_examples=60, deadline=None)
@given(chains)
def test_round_trip_is_exact(params):
    n = params.n_links
    model = compiled(params, u_max=40.0, x_max=0.5)
    assert params_from_model(model) == params
    layout = model_layout(model)
    assert layout.n_links == n and layout.links == ("pole", *(f"pole{i}" for i in range(2, n + 1)))
    assert layout.signs == (1.0,) * (n + 1) and layout.offsets == (0.0,) * n
    assert (layout.track, layout.ctrl_range, layout.force_per_ctrl) == ((-0.5, 0.5), (-40.0, 40.0), 1.0)


@pytest.mark.parametrize("name", ["cartpole", "habib-ayankoso", "uniform-rods", "triple"])
def test_presets_round_trip(name):
    assert params_from_model(compiled(Params.preset(name))) == Params.preset(name)


@pytest.mark.parametrize("n", [1, 3])
def test_the_layout_maps_mujoco_state_onto_ours(n):
    """Through the layout, MuJoCo's accelerations of a model with hinges about -y and a link
    leaning at qpos = 0 equal the closed form's (the state mapping and the offsets are right)."""
    p = random_params(np.random.default_rng(90 + n), n)
    xml = to_mjcf(p).replace(
        'name="hinge" type="hinge" axis="0 1 0"', 'name="hinge" type="hinge" axis="0 -1 0"'
    )
    # link 1 and everything above it turned by 0.3 rad about +y (towards +x) at qpos = 0
    xml = xml.replace('<body name="pole">', '<body name="pole" euler="0 0.3 0">')
    model = mujoco.MjModel.from_xml_string(xml)
    layout = model_layout(model)
    assert layout.signs == (1.0, -1.0, *(1.0,) * (n - 1))
    np.testing.assert_allclose(layout.offsets, [0.3] * n, rtol=1e-14)
    read = params_from_model(model)
    np.testing.assert_allclose(read.as_tuple(), p.as_tuple(), rtol=1e-13, atol=1e-15)
    data = mujoco.MjData(model)
    plant = CartPendulum(p)
    for x in random_states(np.random.default_rng(n), n, 5):
        layout.set_state(data, x)
        np.testing.assert_allclose(layout.state(data.qpos, data.qvel), x, rtol=1e-14, atol=1e-14)
        data.ctrl[0] = 7.0
        mujoco.mj_forward(model, data)
        qacc = layout.signs * np.asarray(data.qacc)
        rel_close(plant.accelerations(x, 7.0), np.r_[qacc[0], np.cumsum(qacc[1:])], 1e-11)
    data.qpos[:] = 0
    mujoco.mj_kinematics(model, data)
    tip = data.site_xpos[0]  # at qpos = 0 the straight chain leans 0.3 rad towards +x
    assert math.atan2(tip[0], tip[2]) == pytest.approx(0.3, rel=1e-12)


def test_gymnasium_inverted_pendulum_is_a_single():
    """Gymnasium's InvertedPendulum: capsules of density 1000, the pole leaning by 0.001 / 0.6."""
    model = load_model(SINGLE_XML)
    p, layout = params_from_model(model), model_layout(model)
    length = math.hypot(0.001, 0.6)  # the pole's fromto="0 0 0 0.001 0 0.6"
    assert p.n_links == 1
    assert math.isclose(p.M, capsule_mass(0.1, 0.1), rel_tol=1e-12)
    assert math.isclose(p.m1, capsule_mass(0.049, length / 2), rel_tol=1e-12)
    assert (p.L1, p.l1) == pytest.approx((length, length / 2), rel=1e-12)
    assert math.isclose(p.J1, capsule_inertia(0.049, length / 2), rel_tol=1e-9)
    assert (p.g, p.b0, p.b1) == (9.81, 1.0, 1.0)
    assert layout.offsets == pytest.approx((math.atan2(0.001, 0.6),), rel=1e-12)
    assert (layout.tip, layout.force_per_ctrl, layout.ctrl_range) == ("cpole", 100.0, (-3.0, 3.0))
    assert layout.track == (-1.0, 1.0) and layout.timestep == 0.02
    # the upright equilibrium is where the pole's centre of mass is straight above the hinge
    data = mujoco.MjData(model)
    data.qpos[1] = -layout.offsets[0]
    mujoco.mj_forward(model, data)
    assert abs(data.xipos[2][0] - data.xanchor[1][0]) < 1e-15 and abs(data.qacc).max() < 1e-12


def test_a_chain_of_hinges_is_found_and_checked():
    triple = to_mjcf(Params.preset("triple"))
    model = mujoco.MjModel.from_xml_string(triple)
    assert params_from_model(model, links=("pole", "pole2", "pole3")) == Params.preset("triple")
    # named links may stop short of the model's chain; then the degrees of freedom do not match
    with pytest.raises(ConfigError, match=r"exactly 3 degrees of freedom \(the slide and 2 hinge"):
        params_from_model(model, links=("pole", "pole2"))
    with pytest.raises(ConfigError, match="link 2 must be a child body of link 1"):
        params_from_model(model, links=("pole", "pole3"))
    with pytest.raises(ConfigError, match="links must name the links' bodies"):
        params_from_model(model, links="pole")
    # two hinge bodies on link 1: not a serial chain
    branch = triple.replace(
        '<body name="pole2"',
        '<body name="side" pos="0 0 0.4"><joint name="side" type="hinge" axis="0 1 0"/>'
        '<inertial pos="0 0 0.1" mass="0.1" diaginertia="1e-3 1e-3 1e-3"/></body>\n<body name="pole2"',
        1,
    )
    with pytest.raises(ConfigError, match=r"a serial chain of links; bodies .*pole2.* hinge on the"):
        params_from_model(mujoco.MjModel.from_xml_string(branch))
    # the last link's tip: without sites, the far end of its one capsule
    no_site = re.sub(r'\n *<site name="tip"[^>]*/>', "", triple)
    assert no_site.count("<site") == 0
    assert params_from_model(mujoco.MjModel.from_xml_string(no_site)) == Params.preset("triple")
    assert model_layout(mujoco.MjModel.from_xml_string(no_site)).tip == "pole3"
    bare = no_site.replace(
        '<geom name="pole3" type="capsule" fromto="0 0 0 0 0 0.4"', '<geom name="pole3" type="sphere"'
    )
    assert bare != no_site
    with pytest.raises(
        ConfigError, match=r"link 3 needs a site at its tip.*0 sites and 0 such geoms; add a site"
    ):
        params_from_model(mujoco.MjModel.from_xml_string(bare))


# ------------------------------------------------------------------ Gymnasium's InvertedPendulum-v5
EXAMPLE = ROOT / "examples" / "gym_balance.py"


def test_inverted_pendulum_adapter_reads_the_state_mujoco_holds():
    from dipcontrol.interop.gym import InvertedPendulumAdapter

    env = gymnasium.make("InvertedPendulum-v5")
    adapter = InvertedPendulumAdapter.from_env(env)
    assert adapter.dt == 0.04 and adapter.params.n_links == 1
    obs, _ = env.reset(seed=3)
    for _ in range(3):
        obs, *_ = env.step(np.array([0.5], np.float32))
    (x, q), (v, w) = env.unwrapped.data.qpos, env.unwrapped.data.qvel
    lean = math.atan2(0.001, 0.6)  # the pole's fromto
    np.testing.assert_allclose(adapter.state(obs), [x, v, q + lean, w], rtol=1e-12, atol=1e-15)
    assert adapter.action(150.0)[0] == pytest.approx(1.5) and adapter.action(-1e4)[0] == -3.0


def test_inverted_pendulum_steps_are_the_model_params_from_model_reads():
    """From each state the env records, dipcontrol's model of ``params_from_model`` driven by the
    env's held force reaches the env's next state (MuJoCo's RK4 at 0.02 s against DOP853)."""
    from scipy.integrate import solve_ivp

    from dipcontrol.interop.gym import InvertedPendulumAdapter

    env = gymnasium.make("InvertedPendulum-v5")
    adapter = InvertedPendulumAdapter.from_env(env)
    plant = CartPendulum(adapter.params)

    def rhs(t: float, z: np.ndarray, u: float) -> np.ndarray:
        return plant.dynamics(z, u)

    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    errors, gaps = [], []
    for _ in range(25):
        ctrl = rng.uniform(-0.05, 0.05)
        x = adapter.state(obs)
        obs, _, terminated, *_ = env.step(np.array([ctrl], np.float32))
        force = float(np.float32(ctrl)) * 100.0  # gear 100
        sol = solve_ivp(rhs, (0, 0.04), x, "DOP853", args=(force,), rtol=1e-12, atol=1e-12)
        errors.append(np.abs(sol.y[:, -1] - adapter.state(obs)).max())
        gaps.append(np.abs(x - adapter.state(obs)).max())
        assert not terminated
    # RK4 at 0.02 s is off by about 1e-7 here; reading the pole as upright at qpos = 0 (no
    # offset) would be off by 2e-3
    assert max(errors) < 1e-6 and min(gaps) > 1e-3


def test_a_dlqr_from_params_from_model_balances_gymnasium_inverted_pendulum():
    """Mirrors the double's test on InvertedDoublePendulum-v5 (tests/interop/test_gym.py): a DLQR designed
    at the env's 0.04 s period runs the full 1000 steps on 20 seeds."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("gym_example", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    results = example.run(seeds=20, env_id="InvertedPendulum-v5")
    assert [r["steps"] for r in results] == [1000] * 20
    assert [r["return"] for r in results] == [1000.0] * 20  # Gymnasium pays 1 per upright step
    assert not any(r["terminated"] for r in results)
    assert max(r["peak_force"] for r in results) < 300  # the motor's limit: ctrl 3 x gear 100


# ------------------------------------------------------------------ the MuJoCo engine for N links
def dlqr_for(params: Params, dt: float = 0.01):
    from dipcontrol.control.state_feedback import DLQR

    n = params.n_links
    return DLQR(CartPendulum(params).linearize(), [10, 1, *(100, 10) * n], 0.01, dt)


@pytest.mark.parametrize(("preset", "timestep"), [("cartpole", 1e-3), ("triple", 2.5e-4)])
def test_mujoco_engine_agrees_with_dop853(preset, timestep):
    """A 100 Hz DLQR in MuJoCo (RK4) and in dipcontrol's DOP853: the same zero-order hold.

    On the triple RK4's error is 1.8e-6 at 1 ms, 1.2e-7 at 0.5 ms and 8e-9 at 0.25 ms (its h^4),
    hence the finer step there."""
    from dipcontrol import simulate
    from dipcontrol.interop.mujoco import simulate as simulate_mujoco

    params = Params.preset(preset)
    n = params.n_links
    x0 = np.zeros(2 * n + 2)
    x0[2::2] = math.radians(3) * (-1.0) ** np.arange(n)
    x_ref = np.r_[0.1, np.zeros(2 * n + 1)]
    ctrl = dlqr_for(params)
    ref = simulate(CartPendulum(params), ctrl, x0, 6.0, x_ref=x_ref)
    mj = simulate_mujoco(params, ctrl, x0, 6.0, x_ref=x_ref, timestep=timestep)
    assert mj.status == ref.status == "stabilized"
    assert mj.x.shape == ref.x.shape == (601, 2 * n + 2) and np.array_equal(mj.t, ref.t)
    assert np.abs(mj.x - ref.x).max() < 2e-8
    # the engine's cost integrals are trapezoid sums on its steps: O(h^2), 2e-5 at 1 ms
    assert mj.integrals["quadratic"] == pytest.approx(ref.integrals["quadratic"], rel=1e-4)
    assert mj.inputs["engine"] == "mujoco"


def test_mujoco_engine_sees_the_top_link_fall():
    """An open loop (zero force) on the triple: MuJoCo and DOP853 stop at the same fall."""
    from dipcontrol import simulate
    from dipcontrol.control.time_varying import OpenLoop
    from dipcontrol.interop.mujoco import simulate as simulate_mujoco

    triple = Params.preset("triple")
    x0 = [0, 0, 0, 0, 0, 0, 0.2, 0]
    zero = OpenLoop(lambda t: 0.0, x_ref=np.zeros(8))
    ref = simulate(CartPendulum(triple), zero, x0, 3.0)
    mj = simulate_mujoco(triple, zero, x0, 3.0)
    assert mj.status == ref.status == "fell"
    assert mj.t_event == pytest.approx(ref.t_event, abs=2e-3)
    assert mj.message == ref.message


# ------------------------------------------------------------------ the Gymnasium environment for N
@pytest.mark.parametrize(("preset", "n"), [("cartpole", 1), ("triple", 3)])
def test_the_environment_takes_any_number_of_links(preset, n):
    import warnings

    from gymnasium.utils.env_checker import check_env

    from dipcontrol import RigEffects
    from dipcontrol.interop.gym import ENV_ID

    env = gymnasium.make(ENV_ID, preset=preset)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # advice about unbounded / unnormalised boxes
        check_env(env.unwrapped)
    assert env.observation_space.shape == (2 * n + 2,)
    obs, info = env.reset(seed=1)
    assert obs.shape == (2 * n + 2,) and np.abs(obs[0::2]).max() <= 0.05
    noisy = gymnasium.make(
        ENV_ID, preset=preset, observation="output", rig=RigEffects(noise_std=[1e-3] * (n + 1))
    )
    y, info = noisy.reset(seed=1)
    assert y.shape == (n + 1,) and np.abs(y - info["state"][0::2]).max() < 1e-2
    with pytest.raises(ConfigError, match=rf"Q must be {2 * n + 2} diagonal entries"):
        gymnasium.make(ENV_ID, preset=preset, Q=[1.0] * 6 if n != 2 else [1.0] * 4)


@pytest.mark.parametrize("preset", ["cartpole", "triple"])
def test_env_steps_are_the_plant_under_a_zero_order_hold(preset):
    """The env's steps equal dipcontrol.simulate (DOP853) of the same 50 Hz DLQR."""
    from dipcontrol import simulate
    from dipcontrol.interop.gym import ControllerPolicy, DoublePendulumCartEnv, StateObservation

    params = Params.preset(preset)
    n = params.n_links
    env = DoublePendulumCartEnv(params, dt=0.02, u_max=50.0)
    ctrl = dlqr_for(params, 0.02)
    x0 = np.r_[0.05, 0.0, np.tile([0.04, 0.0], n)]
    obs, _ = env.reset(options={"x0": x0})
    policy = ControllerPolicy(ctrl, StateObservation(u_max=50.0), 0.02)
    states = [obs]
    for _ in range(100):
        obs, *_ = env.step(policy(obs))
        states.append(obs)
    ref = simulate(CartPendulum(params), ctrl, x0, 2.0, dt_out=0.02, u_max=50.0)
    assert np.abs(np.array(states) - ref.x).max() < 1e-7
    assert np.abs(states[-1][2::2]).max() < 0.01  # and the DLQR brought the links back upright


def test_env_termination_and_reward_for_the_triple():
    from dipcontrol.interop.gym import DoublePendulumCartEnv

    env = DoublePendulumCartEnv(preset="triple", u_max=10.0, dt=0.05)
    env.reset(options={"x0": [0, 0, 0, 0, 0, 0, 0.3, 0]})  # only the top link tilted
    Q = np.diag([1.0, 0.1, 10.0, 0.1, 10.0, 0.1, 10.0, 0.1])  # the documented defaults
    for _ in range(200):
        obs, reward, terminated, _, info = env.step(np.array([0.0], np.float32))
        assert reward == pytest.approx((0.0 if terminated else 1.0) - 0.05 * (obs @ Q @ obs), rel=1e-12)
        if terminated:
            break
    assert terminated and info["status"] == "fell" and np.abs(obs[2::2]).max() >= math.pi / 2
    env.reset(options={"x0": [0.95, 3.0, 0, 0, 0, 0, 0, 0]})
    *_, terminated, _, info = env.step(np.array([10.0], np.float32))
    assert terminated and info["status"] == "left_track"
    with pytest.raises(ConfigError, match="options\\['x0'\\] must be 8 finite numbers"):
        env.reset(options={"x0": [0.0] * 6})


def test_render_draws_every_link():
    from dipcontrol.interop.gym import ENV_ID

    env = gymnasium.make(ENV_ID, preset="triple", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.array([1.0], np.float32))
    frame = env.render()
    assert frame.shape == (288, 512, 3) and frame.dtype == np.uint8
    # the three links in matplotlib's tab:blue, tab:orange and tab:green
    for colour in ((31, 119, 180), (255, 127, 14), (44, 160, 44)):
        assert (np.abs(frame.astype(int) - colour).sum(axis=-1) < 30).sum() > 50


@pytest.mark.parametrize("preset", ["cartpole", "triple"])
def test_cli_run_with_the_mujoco_engine(preset, tmp_path, capsys):
    import json

    from dipcontrol import cli

    common = [
        "run",
        "--preset",
        preset,
        "--t-final",
        "3",
        "--no-plots",
        "--no-animation",
        "--no-report",
        "--json",
    ]
    assert cli.main([*common, "--engine", "mujoco", "--out", str(tmp_path / "mj")]) == 0
    mj = json.loads(capsys.readouterr().out)
    assert cli.main([*common, "--out", str(tmp_path / "ref")]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert (mj["engine"], ref["engine"]) == ("mujoco", "dipcontrol")
    assert mj["status"] == ref["status"] and set(mj["signals"]) == set(ref["signals"])
    assert len(mj["signals"]) == Params.preset(preset).n_links + 1
    assert mj["max_abs_u"] == pytest.approx(ref["max_abs_u"], rel=1e-5)
    for name, signal in ref["signals"].items():
        assert mj["signals"][name]["peak"] == pytest.approx(signal["peak"], rel=1e-5, abs=1e-9)


def test_cli_reads_gymnasium_inverted_pendulum(capsys):
    import json

    from dipcontrol import cli

    assert cli.main(["linearize", "--mjcf", str(SINGLE_XML), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["params"] == params_from_model(load_model(SINGLE_XML)).to_dict()
    assert np.array(out["A"]).shape == (4, 4) and np.array(out["B"]).shape == (4, 1)
