"""The cart with N links: the closed form against SymPy, a rod on a cart, energy, finite differences
and MuJoCo; the double's generated fast path against the closed form."""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import fd_jacobian, random_params, random_states, rel_close
from scipy.integrate import solve_ivp

from dipcontrol import DoublePendulumCart, Params
from dipcontrol.errors import ConfigError, DipcontrolError
from dipcontrol.model.chain import CartPendulum, equilibria, point_names
from dipcontrol.model.params import Link, param_names
from dipcontrol.model.plant import EQUILIBRIA


# ---------------------------------------------------------------- (a) the closed form against SymPy
# N = 4 (derive(4) takes a minute): tests/planning/test_n_links_swingup.py's four links with
# friction compare the CasADi model of derive(4) with the closed form
@pytest.mark.parametrize("n", [1, 2, 3])
def test_closed_form_equals_the_sympy_derivation(n):
    sp = pytest.importorskip("sympy")
    from dipcontrol.model.symbolic import derive

    s = derive(n)
    syms = [s.params[name] for name in param_names(n)] + list(s.state) + [s.u]
    mass = sp.lambdify(syms, s.mass_matrix, "numpy")
    forcing = sp.lambdify(syms, s.forcing, "numpy")
    energy = sp.lambdify(syms, [s.T, s.V], "numpy")
    tip = sp.lambdify(syms, list(s.points["tip"]), "numpy")
    assert list(s.points) == list(point_names(n))
    rng = np.random.default_rng(100 + n)
    for _ in range(3):
        p = random_params(rng, n)
        plant = CartPendulum(p)
        for x in random_states(rng, n, 5):
            u = rng.uniform(-20, 20)
            args = (*p.as_tuple(), *x, u)
            mm = np.asarray(mass(*args), dtype=float)
            f = np.asarray(forcing(*args), dtype=float).ravel()
            rel_close(plant.mass_matrix(x[0::2]), mm, 1e-12)
            rel_close(plant.forcing(x, u), f, 1e-12)
            rel_close(plant.accelerations(x, u), np.linalg.solve(mm, f), 1e-12)
            e = plant.energy(x)
            rel_close(np.array([e.kinetic, e.potential]), np.asarray(energy(*args), dtype=float), 1e-12)
            rel_close(plant.positions(x)["tip"], np.asarray(tip(*args), dtype=float), 1e-12)


def test_sympy_derivation_of_the_double_is_the_default():
    pytest.importorskip("sympy")
    from dipcontrol.model.symbolic import PARAM_NAMES, derive

    assert derive().mass_matrix == derive(2).mass_matrix and param_names(2) == PARAM_NAMES
    assert derive(3).n_links == 3 and derive(3).state.shape == (8, 1)
    with pytest.raises(ValueError, match="n_links"):
        derive(0)


# ---------------------------------------------------------------- (b) the single: a rod on a cart
def test_single_linearisation_is_the_rod_on_a_cart():
    """With D = (M + m)(J + m l^2) - m^2 l^2: A[1,2] = -m^2 l^2 g / D, A[3,2] = (M + m) m g l / D,
    B[1] = (J + m l^2) / D, B[3] = -m l / D (angle from upright, positive towards +x)."""
    for p in (Params.preset("cartpole"), Params(M=0.8, g=9.81, links=(Link(m=0.3, L=0.7, l=0.25, J=0.02),))):
        M, m, lc, J, g = p.M, p.m1, p.l1, p.J1, p.g
        D = (M + m) * (J + m * lc**2) - m**2 * lc**2
        lin = CartPendulum(p).linearize()
        assert lin.A.shape == (4, 4) and lin.B.shape == (4, 1) and lin.C.shape == (2, 4)
        expected_a = np.array(
            [
                [0, 1, 0, 0],
                [0, 0, -(m**2) * lc**2 * g / D, 0],
                [0, 0, 0, 1],
                [0, 0, (M + m) * m * g * lc / D, 0],
            ]
        )
        np.testing.assert_allclose(lin.A, expected_a, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(
            lin.B[:, 0], [0, (J + m * lc**2) / D, 0, -m * lc / D], rtol=1e-13, atol=1e-15
        )
        np.testing.assert_array_equal(lin.C, [[1, 0, 0, 0], [0, 0, 1, 0]])
        assert lin.is_controllable() and lin.poles().real.max() > 1


# ---------------------------------------------------------------- (c) energy in a passive run
@pytest.mark.parametrize("n", [1, 3, 4])
def test_energy_is_conserved_without_friction(n):
    rng = np.random.default_rng(7 + n)
    plant = CartPendulum(random_params(rng, n, friction=False))
    x0 = np.r_[
        0.0, 0.3, np.ravel([[a, w] for a, w in zip(rng.uniform(1, 3, n), rng.uniform(-2, 2, n), strict=True)])
    ]
    e0 = plant.energy(x0).total
    sol = solve_ivp(lambda t, x: plant.dynamics(x), (0, 3), x0, method="DOP853", rtol=1e-13, atol=1e-13)
    assert sol.success and np.ptp(sol.y[2]) > 1  # large motion
    drift = np.abs(plant.energy(sol.y.T).total - e0) / abs(e0)
    assert drift.max() < 1e-9
    # the check can fail: the motion of a last link 1 % heavier does not keep this energy
    p = plant.params
    heavier = (*p.links[:-1], Link(**{**vars(p.links[-1]), "m": 1.01 * p.links[-1].m}))
    wrong = CartPendulum(Params(M=p.M, g=p.g, links=heavier))
    bad = solve_ivp(lambda t, x: wrong.dynamics(x), (0, 3), x0, method="DOP853", rtol=1e-10, atol=1e-10)
    assert np.abs(plant.energy(bad.y.T).total - e0).max() / abs(e0) > 1e-6


# ------------------------------------------------------------ (d) linearisation against finite differences
@pytest.mark.parametrize("name", ["upright", "down-down-down", "up-down-up", "down-up-up", "up-up-down"])
def test_triple_linearisation_equals_finite_differences(name):
    plant = CartPendulum(random_params(np.random.default_rng(11), 3))
    lin = plant.linearize(name)
    assert lin.equilibrium == name and lin.n_states == 8 and lin.C.shape == (4, 8)
    np.testing.assert_allclose(plant.dynamics(lin.x_eq), 0.0, atol=1e-12)
    a, b = fd_jacobian(plant, lin.x_eq, 0.0)
    np.testing.assert_allclose(lin.A, a, rtol=1e-6, atol=1e-7 * np.abs(lin.A).max())
    np.testing.assert_allclose(lin.B, b, rtol=1e-6, atol=1e-7 * np.abs(lin.B).max())


@pytest.mark.parametrize("n", [1, 3, 4])
def test_linearisation_at_any_state_equals_finite_differences(n):
    rng = np.random.default_rng(20 + n)
    plant = CartPendulum(random_params(rng, n))
    x = random_states(rng, n, 1)[0]
    lin = plant.linearize(x, u_eq=3.0)
    a, b = fd_jacobian(plant, x, 3.0)
    np.testing.assert_allclose(lin.A, a, rtol=1e-6, atol=1e-6 * np.abs(a).max())
    np.testing.assert_allclose(lin.B, b, rtol=1e-6, atol=1e-9)


def test_equilibria_names_and_stability():
    assert equilibria(2) == EQUILIBRIA and list(EQUILIBRIA) == ["upright", "down-down", "up-down", "down-up"]
    assert list(equilibria(1)) == ["upright", "down"]
    names = list(equilibria(3))
    assert len(names) == 8 == len(set(names)) and names[:2] == ["upright", "down-down-down"]
    assert equilibria(3)["up-down-up"] == (0.0, np.pi, 0.0)
    plant = CartPendulum(Params.preset("triple"))
    assert np.abs(plant.linearize("down-down-down").poles().real).max() < 1e-9
    for name in names:
        if name != "down-down-down":
            assert plant.linearize(name).poles().real.max() > 0.1, name
    with pytest.raises(DipcontrolError, match="unknown equilibrium 'up-up'; known: upright, down-down-down"):
        plant.equilibrium("up-up")


# ---------------------------------------------------------------- the double: generated code = closed form
@pytest.mark.parametrize(
    "params", [Params(), Params.preset("uniform-rods"), Params(b0=0.2, b1=0.01, b2=0.03, l1=0.2, J1=0.02)]
)
def test_double_fast_path_equals_the_closed_form(params):
    fast, general = DoublePendulumCart(params), CartPendulum(params)
    xs = random_states(np.random.default_rng(5), 2, 40)
    us = np.linspace(-20, 20, 40)
    rel_close(fast.dynamics(xs, us), general.dynamics(xs, us), 1e-12)
    rel_close(fast.mass_matrix(xs[:, 0::2]), general.mass_matrix(xs[:, 0::2]), 1e-13)
    for key in ("kinetic", "potential"):
        rel_close(getattr(fast.energy(xs), key), getattr(general.energy(xs), key), 1e-12)
    for name, pts in general.positions(xs).items():
        rel_close(fast.positions(xs)[name], pts, 1e-13)
    for at in [*EQUILIBRIA, xs[0]]:
        a, b = fast.linearize(at, u_eq=1.5), general.linearize(at, u_eq=1.5)
        rel_close(a.A, b.A, 1e-11)
        rel_close(a.B, b.B, 1e-12)
    assert fast.n_links == general.n_links == 2 and fast.n_states == general.n_states == 6


def test_plants_check_their_inputs():
    plant = CartPendulum(Params.preset("triple"))
    assert plant.dynamics(np.zeros(8)).shape == (8,) and plant.dynamics(np.zeros((3, 8)), 1.0).shape == (3, 8)
    with pytest.raises(DipcontrolError, match=r"shape \(8,\) or \(N, 8\) \[x, xdot, theta1, .*theta3dot\]"):
        plant.dynamics(np.zeros(6))
    with pytest.raises(DipcontrolError, match="u must"):
        plant.dynamics(np.zeros((4, 8)), np.zeros(3))
    with pytest.raises(DipcontrolError, match="q must have shape"):
        plant.mass_matrix(np.zeros(3))
    with pytest.raises(ConfigError, match=r"DoublePendulumCart is the double .* 3 link"):
        DoublePendulumCart(Params.preset("triple"))
    assert repr(plant).startswith("CartPendulum(Params(M=1.0, g=9.81")


# ------------------------------------------------------------ (e) MuJoCo's mj_forward and mjd_transitionFD
def mujoco_accelerations(mujoco, model, data, x: np.ndarray, u: float) -> np.ndarray:
    """MuJoCo's ``qacc`` as ``[xdd, theta1dd, ..., thetaNdd]`` (hinge i > 1 relative to link i-1)."""
    th, w = x[2::2], x[3::2]
    data.qpos[:] = np.r_[x[0], th[0], np.diff(th)]
    data.qvel[:] = np.r_[x[1], w[0], np.diff(w)]
    data.ctrl[0] = u
    mujoco.mj_forward(model, data)
    return np.r_[data.qacc[0], np.cumsum(data.qacc[1:])]


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_accelerations_equal_mujoco(n):
    mujoco = pytest.importorskip("mujoco", reason="the mujoco extra is not installed")
    from dipcontrol.interop.mujoco import to_mjcf

    rng = np.random.default_rng(40 + n)
    presets = {1: [Params.preset("cartpole")], 2: [Params()], 3: [Params.preset("triple")], 4: []}
    for p in [random_params(rng, n), random_params(rng, n), *presets[n]]:
        model = mujoco.MjModel.from_xml_string(to_mjcf(p))
        assert model.nq == n + 1
        data = mujoco.MjData(model)
        plant = CartPendulum(p)
        for x in random_states(rng, n, 10):
            u = rng.uniform(-30, 30)
            rel_close(plant.accelerations(x, u), mujoco_accelerations(mujoco, model, data, x, u), 1e-12)


@pytest.mark.parametrize("n", [1, 3, 4])
def test_linearisation_equals_mujoco_transition_fd(n):
    """With the explicit Euler integrator (eulerdamp off) one step is ``v+ = v + h qacc``, so the
    velocity rows of ``mjd_transitionFD`` give d qacc / d(q, v, u); mapped from MuJoCo's relative
    hinges onto the absolute angles."""
    mujoco = pytest.importorskip("mujoco", reason="the mujoco extra is not installed")
    from dipcontrol.interop.mujoco import to_mjcf

    p = random_params(np.random.default_rng(60 + n), n)
    h, nv = 1e-4, n + 1
    model = mujoco.MjModel.from_xml_string(to_mjcf(p, timestep=h))
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    data = mujoco.MjData(model)
    Ad, Bd = np.zeros((2 * nv, 2 * nv)), np.zeros((2 * nv, 1))
    mujoco.mjd_transitionFD(model, data, 1e-6, True, Ad, Bd, None, None)
    Am = np.zeros((2 * nv, 2 * nv))
    Am[:nv, nv:] = np.eye(nv)
    Am[nv:] = (Ad[nv:] - np.hstack([np.zeros((nv, nv)), np.eye(nv)])) / h
    Bm = np.r_[np.zeros((nv, 1)), Bd[nv:] / h]
    # absolute = T relative (theta_i = sum of the hinge angles up to i), for q and for v
    T = np.eye(nv)
    T[1:, 1:] = np.tril(np.ones((n, n)))
    perm = np.ravel([[i, nv + i] for i in range(nv)])  # [q, v] -> [x, xd, th1, th1d, ...]
    P = np.kron(np.eye(2), T)[perm]
    A, B = P @ Am @ np.linalg.inv(P), P @ Bm
    lin = CartPendulum(p).linearize()
    assert np.abs(A - lin.A).max() <= 1e-6 * np.abs(lin.A).max()
    assert np.abs(B - lin.B).max() <= 1e-6 * np.abs(lin.B).max()


# ---------------------------------------------------------------- the one stage left for the double
def test_the_ensemble_plan_refuses_other_than_two_links_in_one_line():
    """Every stage takes N links; the ensemble plan (which samples the double's parameters) refuses
    a single in one line."""
    from dipcontrol.planning.ensemble import plan_ensemble
    from dipcontrol.planning.plan import plan_swingup

    cartpole = Params.preset("cartpole")
    plan = plan_swingup(cartpole, T=2.0, N=20, starts=1)
    with pytest.raises(ConfigError, match=r"^plan_ensemble supports the double \(2 links\) only") as info:
        plan_ensemble(plan, [cartpole])
    assert "1 link" in str(info.value) and "\n" not in str(info.value)
