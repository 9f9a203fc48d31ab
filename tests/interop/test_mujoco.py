"""MuJoCo in and out: the round trip, and MuJoCo's own dynamics and linearisation against ours.

The expected values come from MuJoCo (``mj_forward``'s ``qacc``, ``mjd_transitionFD``) and
from closed-form capsule geometry, never from dipcontrol's model.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dipcontrol import DoublePendulumCart, Params, simulate
from dipcontrol.control.state_feedback import DLQR, LQR
from dipcontrol.errors import ConfigError, ParameterError

mujoco = pytest.importorskip("mujoco", reason="the mujoco extra is not installed")
gymnasium = pytest.importorskip("gymnasium", reason="the gym extra is not installed")

from dipcontrol.interop.mujoco import (  # noqa: E402
    load_model,
    model_layout,
    params_from_model,
    to_mjcf,
)
from dipcontrol.interop.mujoco import simulate as simulate_mujoco  # noqa: E402

GYM_XML = Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / "inverted_double_pendulum.xml"

positive = st.floats(0.05, 5.0)
_offset = st.one_of(st.just(0.0), st.floats(0.01, 1.2))
params_strategy = st.builds(
    lambda M, m1, m2, L1, L2, f1, f2, j1, j2, g, b0, b1, b2: Params(
        M=M,
        m1=m1,
        m2=m2,
        L1=L1,
        L2=L2,
        l1=f1 * L1,
        l2=f2 * L2,
        J1=j1 * m1 * L1**2,
        J2=j2 * m2 * L2**2,
        g=g,
        b0=b0,
        b1=b1,
        b2=b2,
    ),
    positive,
    positive,
    positive,
    st.floats(0.1, 2.0),
    st.floats(0.1, 2.0),
    # centre-of-mass offsets: 0, or at least 1 % of the link. MuJoCo zeroes the effect of an
    # offset below about 1e-7 m (l2 = 6e-8 m: its theta2'' is 0 where dipcontrol's scales
    # linearly with l2 and both agree from 1e-6 m on), not a physical case.
    _offset,
    _offset,
    st.floats(1e-3, 0.3),
    st.floats(1e-3, 0.3),
    st.floats(1.0, 20.0),
    st.floats(0.0, 2.0),
    st.floats(0.0, 0.5),
    st.floats(0.0, 0.5),
)


def compiled(params: Params, **kwargs) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(to_mjcf(params, **kwargs))


@settings(max_examples=40, deadline=None)
@given(params_strategy)
def test_round_trip_is_exact(params):
    assert params_from_model(compiled(params)) == params


def mujoco_accelerations(model, data, x, u):
    """[xdd, theta1dd, theta2dd] by MuJoCo for dipcontrol's state (hinge 2 relative, about +y)."""
    data.qpos[:] = [x[0], x[2], x[4] - x[2]]
    data.qvel[:] = [x[1], x[3], x[5] - x[3]]
    data.ctrl[0] = u
    mujoco.mj_forward(model, data)
    xdd, a1, a_rel = data.qacc
    return np.array([xdd, a1, a1 + a_rel])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(params_strategy, st.integers(0, 2**32 - 1))
def test_accelerations_equal_mujoco(params, seed):
    model = compiled(params)
    data = mujoco.MjData(model)
    plant = DoublePendulumCart(params)
    rng = np.random.default_rng(seed)
    for _ in range(20):
        x = rng.uniform(-1, 1, 6) * [1, 2, np.pi, 5, np.pi, 5]
        u = rng.uniform(-30, 30)
        expected = mujoco_accelerations(model, data, x, u)
        ours = plant.dynamics(x, u)[[1, 3, 5]]
        assert np.allclose(ours, expected, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(expected).max()))


def mujoco_linearisation(params: Params, h: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """Continuous A, B at upright from MuJoCo's finite-difference transition matrices.

    With the explicit Euler integrator (``eulerdamp`` off) one step is ``v+ = v + h qacc(q, v, u)``,
    so the velocity rows of the transition matrices are ``[0 I] + h d qacc / d(q, v)`` and ``h
    d qacc / du`` exactly; the state is then mapped from MuJoCo's ``[q, v]`` with the relative
    hinge 2 onto dipcontrol's order.
    """
    model = compiled(params, timestep=h)
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    data = mujoco.MjData(model)
    Ad, Bd = np.zeros((6, 6)), np.zeros((6, 1))
    mujoco.mjd_transitionFD(model, data, 1e-6, True, Ad, Bd, None, None)
    Am = np.zeros((6, 6))
    Am[:3, 3:] = np.eye(3)
    Am[3:] = (Ad[3:] - np.hstack([np.zeros((3, 3)), np.eye(3)])) / h
    Bm = np.zeros((6, 1))
    Bm[3:] = Bd[3:] / h
    # dipcontrol s = P m with m = [x, theta1, phi, xd, theta1d, phid], theta2 = theta1 + phi
    P = np.zeros((6, 6))
    for row, cols in enumerate(([0], [3], [1], [4], [1, 2], [4, 5])):
        P[row, cols] = 1.0
    return P @ Am @ np.linalg.inv(P), P @ Bm


@pytest.mark.parametrize(
    "params",
    [
        Params(),
        Params.preset("uniform-rods"),
        Params(b0=0.4, b1=0.03, b2=0.08, l1=0.2, J1=0.02, g=9.81),
        Params(M=2.0, m1=0.1, m2=1.5, L1=1.2, L2=0.3, l1=0.9, l2=0.05, J1=0.3, J2=0.001, b2=0.2),
    ],
)
def test_linearisation_equals_mujoco_finite_differences(params):
    A, B = mujoco_linearisation(params)
    lin = DoublePendulumCart(params).linearize()
    assert np.abs(A - lin.A).max() <= 1e-6 * np.abs(lin.A).max()
    assert np.abs(B - lin.B).max() <= 1e-6 * np.abs(lin.B).max()
    # the check can fail: a 1 % error in one mass shows
    wrong = DoublePendulumCart(Params(**{**params.to_dict(), "m2": params.m2 * 1.01})).linearize()
    assert np.abs(A - wrong.A).max() > 1e-4 * np.abs(lin.A).max()


def test_gymnasium_model_geometry():
    """Gymnasium's InvertedDoublePendulum: capsules of density 1000 (MuJoCo's default)."""
    params = params_from_model(load_model(GYM_XML))
    rho = 1000.0

    def capsule_mass(radius, half_length):
        return rho * (math.pi * radius**2 * 2 * half_length + 4 / 3 * math.pi * radius**3)

    assert math.isclose(params.M, capsule_mass(0.1, 0.1), rel_tol=1e-12)
    assert math.isclose(params.m1, capsule_mass(0.045, 0.3), rel_tol=1e-12)
    assert params.m2 == params.m1
    assert (params.L1, params.L2, params.l1, params.l2) == pytest.approx((0.6, 0.6, 0.3, 0.3))
    assert params.g == 9.81 and (params.b0, params.b1, params.b2) == (0.05, 0.05, 0.05)
    # a solid capsule about a transverse axis through its centre: cylinder + two hemispheres
    r, a = 0.045, 0.3
    m_cyl, m_hemi = rho * math.pi * r**2 * 2 * a, rho * 2 / 3 * math.pi * r**3
    J = m_cyl * (r**2 / 4 + (2 * a) ** 2 / 12) + 2 * m_hemi * (83 / 320 * r**2 + (a + 3 * r / 8) ** 2)
    assert math.isclose(params.J1, J, rel_tol=1e-9) and math.isclose(params.J2, J, rel_tol=1e-9)
    layout = model_layout(load_model(GYM_XML))
    assert layout.force_per_ctrl == 500.0 and layout.ctrl_range == (-1.0, 1.0)
    assert layout.track == (-1.0, 1.0) and layout.signs == (1.0, 1.0, 1.0)
    assert (layout.cart, layout.links, layout.tip) == ("cart", ("pole", "pole2"), "tip")


def test_body_names_as_keywords():
    model = load_model(GYM_XML)
    assert params_from_model(model, cart="cart", links=("pole", "pole2")) == params_from_model(model)
    with pytest.raises(ConfigError, match="no body named 'pole3'"):
        params_from_model(model, links=("pole", "pole3"))


def test_a_hinge_about_minus_y_counts_backwards():
    xml = to_mjcf(Params()).replace(
        'name="hinge" type="hinge" axis="0 1 0"', 'name="hinge" type="hinge" axis="0 -1 0"'
    )
    model = mujoco.MjModel.from_xml_string(xml)
    layout = model_layout(model)
    assert layout.signs == (1.0, -1.0, 1.0) and params_from_model(model) == Params()
    data = mujoco.MjData(model)
    x = np.array([0.1, 0.2, 0.3, -0.4, -0.2, 0.5])
    layout.set_state(data, x)
    assert np.array_equal(layout.state(data.qpos, data.qvel), x)
    mujoco.mj_kinematics(model, data)
    hinge2 = data.xanchor[2]
    # theta1 = 0.3 tilts link 1 towards +x whatever the axis' sign
    assert hinge2[0] == pytest.approx(0.1 + 0.45 * math.sin(0.3))


BROKEN = [
    ('name="hinge" type="hinge" axis="0 1 0"', 'name="hinge" type="hinge" axis="1 0 0"', "hinge 1 along y"),
    (
        'name="hinge2" type="hinge" axis="0 1 0"',
        'name="hinge2" type="hinge" axis="0 0.6 0.8"',
        "hinge 2 along y, parallel",
    ),
    ('type="slide" axis="1 0 0"', 'type="slide" axis="0 0 1"', "slide joint along x"),
    ('gravity="0 0 -9.8"', 'gravity="1 0 -9.8"', "gravity along -z"),
    ('type="slide" axis="1 0 0"', 'type="slide" axis="1 0 0" frictionloss="0.1"', "frictionloss"),
    ('name="hinge" type="hinge"', 'name="hinge" type="hinge" armature="0.01"', "armature"),
    ('name="hinge2" type="hinge"', 'name="hinge2" type="hinge" stiffness="1"', "stiffness"),
    ('<site name="tip"', '<site name="end"', None),  # the only site is still the tip
    (
        '<body name="pole2" pos="0 0 0.45">',
        '<body name="pole2" pos="0.01 0 0.45">',
        "centre of mass of link 1 on the line from its hinge to hinge 2",  # link 1 bent
    ),
    ('<inertial pos="0 0 0.35"', '<inertial pos="0.02 0 0.35"', "centre of mass of link 2"),
    ("<option ", '<option density="1.2" ', "fluid forces"),
]


@pytest.mark.parametrize(("old", "new", "message"), BROKEN)
def test_each_assumption_is_checked_and_named(old, new, message):
    xml = to_mjcf(Params())
    assert old in xml
    model = mujoco.MjModel.from_xml_string(xml.replace(old, new, 1))
    if message is None:
        assert params_from_model(model) == Params()
        return
    with pytest.raises(ConfigError, match=message) as info:
        params_from_model(model)
    assert "\n" not in str(info.value) and str(info.value).startswith("assumption failed")


def test_extra_degrees_of_freedom_and_missing_tip():
    xml = to_mjcf(Params())
    free = xml.replace(
        "<worldbody>",
        '<worldbody><body name="ball" pos="2 0 1"><freejoint/>'
        '<inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/></body>',
    )
    with pytest.raises(ConfigError, match="exactly 3 degrees of freedom"):
        params_from_model(mujoco.MjModel.from_xml_string(free))
    no_tip = xml.replace('<site name="tip"', '<site name="a"').replace(
        "</body>\n      </body>", '<site name="b"/></body>\n      </body>', 1
    )
    with pytest.raises(ConfigError, match="needs a site at its tip"):
        params_from_model(mujoco.MjModel.from_xml_string(no_tip))


def test_to_mjcf_refuses_zero_inertia_and_bad_files(tmp_path):
    with pytest.raises(ParameterError, match="J1=0: MuJoCo needs"):
        to_mjcf(Params(J1=0.0))
    with pytest.raises(ConfigError, match="does not exist"):
        load_model(tmp_path / "nowhere.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body></mujoco>", encoding="utf-8")
    with pytest.raises(ConfigError, match="MuJoCo cannot compile"):
        load_model(bad)


X0 = [0.0, 0.0, math.radians(5), 0.0, math.radians(5), 0.0]
X_REF = [0.1, 0, 0, 0, 0, 0]


@pytest.mark.slow
def test_mujoco_engine_agrees_with_dop853():
    params = Params(b0=0.2, b1=0.01, b2=0.02)
    lin = DoublePendulumCart(params).linearize()
    plant = DoublePendulumCart(params)
    sampled = DLQR(lin, [10, 1, 100, 50, 1000, 1000], 0.01, 0.01)
    ref = simulate(plant, sampled, X0, 10.0, x_ref=X_REF)
    mj = simulate_mujoco(params, sampled, X0, 10.0, x_ref=X_REF)
    assert mj.status == ref.status == "stabilized"
    assert np.array_equal(mj.t, ref.t)
    assert np.abs(mj.x - ref.x).max() < 1e-8  # the same zero-order hold, RK4 at 1 ms vs DOP853
    assert mj.inputs["engine"] == "mujoco"
    continuous = LQR(lin, [10, 1, 100, 50, 1000, 1000], 0.01)
    ref = simulate(plant, continuous, X0, 3.0, x_ref=X_REF)
    mj = simulate_mujoco(params, continuous, X0, 3.0, x_ref=X_REF)
    assert np.abs(mj.x - ref.x).max() < 1e-4
    assert mj.integrals["itse"] == pytest.approx(ref.integrals["itse"], rel=1e-4)


def test_mujoco_engine_sees_a_fall_like_dop853():
    lin = DoublePendulumCart(Params()).linearize()
    weak = DLQR(lin, [1, 1, 1, 1, 1, 1], 100.0, 0.01)
    x0 = [0, 0, math.radians(20), 0, math.radians(-20), 0]
    ref = simulate(DoublePendulumCart(Params()), weak, x0, 2.0, u_max=5.0)
    mj = simulate_mujoco(Params(), weak, x0, 2.0, u_max=5.0)
    assert mj.status == ref.status == "fell"
    assert mj.t_event == pytest.approx(ref.t_event, abs=2e-3)
    assert np.abs(mj.u).max() <= 5.0
    from dipcontrol.sim import RigEffects
    from dipcontrol.sim.options import SimOptions

    same = simulate_mujoco(Params(), weak, x0, 2.0, SimOptions(u_max=5.0))  # the runner's call
    np.testing.assert_array_equal(same.x, mj.x)
    with pytest.raises(ConfigError, match="no rig effects"):
        simulate_mujoco(Params(), weak, x0, 2.0, SimOptions(effects=RigEffects(delay=0.01)))


def test_cli_reads_an_mjcf_file(tmp_path, capsys):
    import json

    from dipcontrol import cli

    assert cli.main(["linearize", "--mjcf", str(GYM_XML), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["params"] == params_from_model(load_model(GYM_XML)).to_dict()
    broken = tmp_path / "tilted.xml"
    broken.write_text(to_mjcf(Params()).replace('gravity="0 0 -9.8"', 'gravity="3 0 -9.8"'), encoding="utf-8")
    for command in ("linearize", "analyze"):
        extra = ["roa"] if command == "analyze" else []
        assert cli.main([command, *extra, "--mjcf", str(broken)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: assumption failed: gravity along -z") and err.count("\n") == 1
    assert cli.main(["linearize", "--mjcf", str(GYM_XML), "--preset", "uniform-rods"]) == 2
    assert "not allowed with" in capsys.readouterr().err


@pytest.mark.slow
def test_cli_run_with_the_mujoco_engine(tmp_path, capsys):
    import json

    from dipcontrol import cli

    model = tmp_path / "model.xml"
    model.write_text(to_mjcf(Params(b0=0.1)), encoding="utf-8")
    common = [
        "run",
        "--mjcf",
        str(model),
        "--t-final",
        "4",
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
    assert mj["status"] == ref["status"]
    assert mj["max_abs_u"] == pytest.approx(ref["max_abs_u"], rel=1e-6)
    assert mj["signals"]["cart"]["peak"] == pytest.approx(ref["signals"]["cart"]["peak"], rel=1e-5)
    assert 'engine = "mujoco"' in (tmp_path / "mj" / "scenario.toml").read_text(encoding="utf-8")
    assert cli.main(["run", "--engine", "mujoco", "--plant", "linear", "--out", str(tmp_path / "bad")]) == 2
    assert "engine = 'mujoco' simulates the nonlinear plant" in capsys.readouterr().err
