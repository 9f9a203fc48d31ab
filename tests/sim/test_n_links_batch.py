"""The batch kernel for N links (issue 18): the closed form of the chain compiled for the block
kernel, against a NumPy RK4 of :class:`~dipcontrol.model.chain.CartPendulum` (N = 1, 3), and
the double's generated fast path against the general path at N = 2; tuning, equal-tilt ROA and
Monte Carlo for N links against independent integrations and SciPy's CARE."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg
from _helpers import batch_keywords
from scipy.integrate import solve_ivp

from dipcontrol.analysis.robustness import PERTURBED, monte_carlo, perturbed_names, sample_params
from dipcontrol.cli import main
from dipcontrol.control.presets import paper_setpoint, paper_x0
from dipcontrol.control.state_feedback import LQR
from dipcontrol.errors import ConfigError
from dipcontrol.formats import read_toml
from dipcontrol.model.chain import CartPendulum
from dipcontrol.model.params import Link, Params, param_names
from dipcontrol.sim import RigEffects
from dipcontrol.sim import batch as batch_module
from dipcontrol.sim.batch import (
    COMPLETED,
    DIVERGED,
    FELL,
    LEFT_TRACK,
    AffineLaw,
    BatchEffects,
    BatchLimits,
    block_kernel,
    simulate_batch,
)
from dipcontrol.sim.batch.jit import physics_key
from dipcontrol.tuning.objectives import Objective
from dipcontrol.tuning.search import tune
from dipcontrol.tuning.space import SPACES, SearchSpace, space_entries

DT = 1e-3


def chain_params(n_links: int) -> Params:
    """N uneven links with joint friction (every term of the closed form is exercised)."""
    links = tuple(
        Link(m=0.3 - 0.05 * i, L=0.4 - 0.05 * i, l=0.18 - 0.02 * i, J=0.004 - 0.0005 * i, b=0.002 * (i + 1))
        for i in range(n_links)
    )
    return Params(M=1.2, g=9.81, b0=0.1, links=links)


def lqr_gain(plant: CartPendulum) -> np.ndarray:
    """LQR gain (2N+2,) for Q = I, R = 1 on the upright linearisation (SciPy's CARE)."""
    lin = plant.linearize()
    S = scipy.linalg.solve_continuous_are(lin.A, lin.B, np.eye(plant.n_states), np.eye(1))
    return (lin.B.T @ S)[0]


def numpy_rk4(plant, K, x0, n_steps, u_max=np.inf):
    """RK4 of ``plant.dynamics`` over all rows at once, u held over each step; states (steps+1, k, ns)
    and forces (steps, k)."""
    x = np.array(x0, dtype=float)
    states, forces = [x], []
    for _ in range(n_steps):
        u = np.clip(-(x @ K), -u_max, u_max)
        k1 = plant.dynamics(x, u)
        k2 = plant.dynamics(x + DT / 2 * k1, u)
        k3 = plant.dynamics(x + DT / 2 * k2, u)
        k4 = plant.dynamics(x + DT * k3, u)
        x = x + DT / 6 * (k1 + 2 * (k2 + k3) + k4)
        states.append(x)
        forces.append(u)
    return np.array(states), np.array(forces)


def tilted_states(n_links: int, tilts: list[float]) -> np.ndarray:
    """States (k, 2N+2) at rest with every link tilted by one angle each (rad), alternating sign."""
    x0 = np.zeros((len(tilts), 2 * n_links + 2))
    signs = (-1.0) ** np.arange(n_links)
    x0[:, 2::2] = np.outer(tilts, signs)
    return x0


@pytest.mark.parametrize("n_links", [1, 3])  # the kernel is compiled per N from one source
def test_general_kernel_is_the_numpy_rk4_of_the_chain(n_links):
    """States, peak force and effort of stabilised rows equal a NumPy RK4 of the closed form."""
    params = chain_params(n_links)
    plant = CartPendulum(params)
    K = lqr_gain(plant)
    x0 = tilted_states(n_links, [0.005, 0.01, 0.02]) / n_links**2  # the triple's LQR saturates
    x0[:, 1] = np.array([0.0, 0.05, -0.1]) / n_links**2
    x0[:, -1] = np.array([0.05, 0.0, -0.05]) / n_links**2
    steps = 600
    ref, u = numpy_rk4(plant, K, x0, steps, u_max=30.0)
    res = simulate_batch(params, AffineLaw(K=K), x0, steps * DT, dt=DT, limits=BatchLimits(u_max=30.0))
    assert res.x_final.shape == (3, 2 * n_links + 2)
    assert list(res.status) == [COMPLETED] * 3
    np.testing.assert_allclose(res.t_end, steps * DT, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.x_final, ref[-1], rtol=0, atol=1e-11)
    np.testing.assert_allclose(res.max_abs_u, np.abs(u).max(axis=0), rtol=1e-11)
    np.testing.assert_allclose(res.effort, DT * (u**2).sum(axis=0), rtol=1e-10)  # exact for a ZOH
    # the parameters as rows of Params.as_tuple() (5 N + 3 values) give the same rows
    rows = np.tile(params.as_tuple(), (3, 1))
    again = simulate_batch(rows, AffineLaw(K=K), x0, steps * DT, dt=DT, limits=BatchLimits(u_max=30.0))
    np.testing.assert_array_equal(again.x_final, res.x_final)


def test_statuses_of_a_triple():
    """Fell (on the outermost link alone), left the track and completed, each where the NumPy RK4
    of the closed form says, and diverged."""
    params = chain_params(3)
    plant = CartPendulum(params)
    K = lqr_gain(plant)
    x0 = np.zeros((3, 8))
    x0[0, 6] = 0.3  # only theta3 tilted, open loop: falls by theta3 first
    x0[1, 1] = 1.0  # coasting cart, links upright at rest: leaves x_max = 0.05 before they fall
    x0[2, 2::2] = 0.001
    gains = np.stack([np.zeros(8), np.zeros(8), K])
    fall, x_max = 0.6, 0.05
    res = simulate_batch(
        params, AffineLaw(K=gains), x0, 2.0, dt=DT, limits=BatchLimits(x_max=x_max, fall_angle=fall)
    )
    assert list(res.status) == [FELL, LEFT_TRACK, COMPLETED]
    ref, _ = numpy_rk4(plant, np.zeros(8), x0[:2], 2000)
    angles = np.abs(ref[:, 0, 2::2])
    step = np.argmax(angles.max(axis=1) > fall)
    assert np.argmax(angles[step]) == 2  # the third link is the one that fell
    np.testing.assert_allclose(res.t_end[0], step * DT, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.x_final[0], ref[step, 0], rtol=0, atol=1e-10)
    left = np.argmax(np.abs(ref[:, 1, 0]) > x_max)
    np.testing.assert_allclose(res.t_end[1], left * DT, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.x_final[1], ref[left, 1], rtol=0, atol=1e-12)
    balanced, _ = numpy_rk4(plant, K, x0[2:], 2000)
    np.testing.assert_allclose(res.x_final[2], balanced[-1, 0], rtol=0, atol=1e-12)
    assert np.abs(balanced[:, 0, 0]).max() < x_max and np.abs(res.x_final[2, 2::2]).max() < 1e-3
    wild = simulate_batch(
        params, AffineLaw(K=np.full(8, 1e9)), x0[2], 1000.0, limits=BatchLimits(fall_angle=np.inf)
    )
    assert wild.status[0] == DIVERGED and wild.t_end[0] < 0.1  # after a few of the 10^6 steps
    assert np.all(np.isfinite(wild.x_final)) and np.isfinite(wild.itse[0])


@pytest.mark.slow
def test_double_fast_path_equals_the_general_path(monkeypatch):
    """The double's generated model (ideal and block kernels) against the closed form of the chain
    at N = 2: same statuses and states to 1e-9, with rig effects and per-row plants."""
    params = Params(b0=0.05, b1=0.001, b2=0.002)
    plant = CartPendulum(params)
    K = lqr_gain(plant)
    n = 6
    x0 = tilted_states(2, [0.02, 0.1, 0.2, 0.3, 0.05, 0.4])
    rows = np.tile(params.as_tuple(), (n, 1))
    rows[:, 0] *= np.linspace(0.8, 1.2, n)  # a plant per row
    kw = dict(u_max=20.0, x_max=0.8, fall_angle=1.0, band=np.full(6, 0.01), q_diag=np.ones(6), r=0.1)
    rig = dict(
        sample_time=2e-3, delay=2e-3, actuator_tau=5e-3, noise_std=(1e-4, 1e-3, 1e-3), seeds=np.arange(n)
    )
    fast = [
        simulate_batch(**batch_keywords(params=rows, K=K, x0=x0, t_final=3.0, dt=DT, **kw)),
        simulate_batch(**batch_keywords(params=rows, K=K, x0=x0, t_final=3.0, dt=DT, **kw, **rig)),
    ]
    monkeypatch.setattr(batch_module, "CHAIN_PHYSICS", True)
    general = [
        simulate_batch(**batch_keywords(params=rows, K=K, x0=x0, t_final=3.0, dt=DT, **kw)),
        simulate_batch(**batch_keywords(params=rows, K=K, x0=x0, t_final=3.0, dt=DT, **kw, **rig)),
    ]
    for a, b in zip(fast, general, strict=True):
        assert len(set(a.status_names())) > 1  # not every row the same
        np.testing.assert_array_equal(a.status, b.status)
        np.testing.assert_allclose(a.t_end, b.t_end, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.x_final, b.x_final, rtol=0, atol=1e-9)
        for name in ("max_abs_u", "effort", "itse", "quadratic"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-9, err_msg=name)
        np.testing.assert_allclose(a.last_outside, b.last_outside, rtol=0, atol=1e-9)


def test_rig_effects_take_n_plus_one_outputs():
    """Noise and quantisation act on [x, theta1..thetaN]: pre-drawn noise equals its seeded draw,
    and zero effects are the ideal loop."""
    params = chain_params(3)
    K = lqr_gain(CartPendulum(params))
    x0 = tilted_states(3, [0.02, 0.04])
    std = np.array([1e-4, 1e-3, 2e-3, 3e-3])
    seeded = simulate_batch(
        params,
        AffineLaw(K=K),
        x0,
        1.0,
        dt=DT,
        effects=BatchEffects(noise_std=std, seed=[3, 4], counts_per_rev=4096),
    )
    noise = np.stack([np.random.default_rng(s).normal(0.0, 1.0, (1000, 4)) * std for s in (3, 4)])
    drawn = simulate_batch(
        params, AffineLaw(K=K), x0, 1.0, dt=DT, effects=BatchEffects(noise=noise, counts_per_rev=4096)
    )
    np.testing.assert_array_equal(seeded.x_final, drawn.x_final)
    ideal = simulate_batch(params, AffineLaw(K=K), x0, 1.0, dt=DT)
    assert np.all(seeded.status == COMPLETED) and np.all(seeded.x_final != ideal.x_final)
    none = simulate_batch(
        params, AffineLaw(K=K), x0, 1.0, dt=DT, effects=BatchEffects(noise=np.zeros((1, 1000, 4)))
    )
    np.testing.assert_array_equal(none.x_final, ideal.x_final)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(K=np.zeros(6)), r"K must have shape \(8,\), \(n, 8\)"),
        (dict(x0=np.zeros(6)), r"x0 must have shape \(8,\)"),
        (dict(band=np.full(6, 0.1)), "band must be 8 numbers"),
        (dict(noise_std=(1e-3, 0, 0), seeds=1), r"noise_std must have shape \(4,\)"),
        (dict(params=np.ones(17)), r"params must have shape \(13,\)"),
    ],
)
def test_bad_input_names_the_chains_sizes(kwargs, match):
    call = dict(params=Params.preset("triple"), K=np.zeros(8), x0=np.zeros(8), t_final=0.1)
    call.update(kwargs)
    with pytest.raises(ConfigError, match=match) as info:
        simulate_batch(**batch_keywords(**call))
    assert "\n" not in str(info.value)


def test_chain_kernels_are_made_once_per_n_and_keyed_by_it():
    kernel = block_kernel.chain_kernel(3)
    assert block_kernel.chain_kernel(3) is kernel
    cells = [cell.cell_contents for cell in kernel.py_func.__closure__]
    assert physics_key() in cells and 3 in cells


# ------------------------------------------------------------------ tuning and robustness for N links


def test_search_spaces_for_n_links():
    """``paper`` weights the positions (the paper's Q11, Q33, Q55 for the double), ``diagonal``
    every entry; the entries not searched are 1."""
    assert space_entries("paper", 2) == SPACES["paper"] and space_entries("diagonal", 2) == SPACES["diagonal"]
    space = SearchSpace("paper", "linear", n_links=3)
    assert space.genes() == ["Q11", "Q33", "Q55", "Q77", "R"]
    Q, R = space.weights([[2.0, 3.0, 4.0, 5.0, 0.5]])
    np.testing.assert_array_equal(Q, [[2, 1, 3, 1, 4, 1, 5, 1]])
    np.testing.assert_array_equal(R, [0.5])
    assert SearchSpace("diagonal", n_links=1).genes() == ["Q11", "Q22", "Q33", "Q44", "R"]
    with pytest.raises(ConfigError, match="lower bounds of space paper need 5 finite numbers"):
        SearchSpace("paper", lower=[1, 1, 1, 1e-3], n_links=3)


def test_linear_j_optim_of_a_triple_is_the_integrated_closed_loop():
    """The closed-form eq. (30) terms on 8 states against a DOP853 integration of the linear loop."""
    params = Params.preset("triple")
    objective = Objective("j_optim", "linear", params)
    Q, R = np.array([[10.0, 1, 50, 1, 20, 1, 5, 1]]), np.array([0.1])
    scores = objective(Q, R)
    lin = CartPendulum(params).linearize()
    K = scores.K[0]
    z0 = paper_x0(3) - paper_setpoint(3)
    w = np.tile([1.0, 0.0], 4)

    def rhs(t, y):
        z = y[:8]
        u = -(K @ z)[0]
        return np.r_[(lin.A - lin.B @ K) @ z, 0.5 * R[0] * u * u, t * z @ (w * z)]

    y = solve_ivp(rhs, (0, 60), np.r_[z0, 0, 0], method="DOP853", rtol=1e-11, atol=1e-14).y[:, -1]
    np.testing.assert_allclose(scores.terms["effort"][0], y[8], rtol=1e-6)
    np.testing.assert_allclose(scores.terms["itse"][0], y[9], rtol=1e-6)
    S = scipy.linalg.solve_continuous_are(lin.A, lin.B, np.diag(Q[0]), R[:, None])
    np.testing.assert_allclose(K, lin.B.T @ S / R[0], rtol=1e-8)


def test_nonlinear_scores_of_a_triple_approach_the_linear_ones_for_small_starts():
    """On the batch kernel from a start 100 times smaller than the paper's, ITSE and effort equal
    the linear plant's closed forms, up to the zero-order hold (first order in dt: the error
    halves with dt) and the nonlinearity (~1e-4 at this amplitude)."""
    params = Params.preset("triple")
    small = dict(x0=paper_x0(3) * 1e-2, x_ref=paper_setpoint(3) * 1e-2)
    Q, R = np.array([[10.0, 1, 50, 1, 20, 1, 5, 1]]), np.array([0.1])
    linear = Objective("j_optim", "linear", params, **small)(Q, R)
    errors = []
    for dt in (4e-4, 2e-4):
        nonlinear = Objective("j_optim", "nonlinear", params, t_final=20.0, dt=dt, **small)(Q, R)
        assert not nonlinear.failed[0]
        errors.append([nonlinear.terms[t][0] / linear.terms[t][0] - 1 for t in ("itse", "effort")])
    errors = np.abs(errors)
    assert np.all(errors[1] < 2e-3)
    assert np.all(errors[1] < 0.7 * errors[0])  # converging with dt


def test_tune_the_single_gives_the_lqr_of_its_winner():
    result = tune("pso", population=6, generations=2, params=Params.preset("cartpole"))
    assert result.Q.shape == (4,) and result.K.shape == (1, 4) and result.feasible
    assert result.nonlinear_status == "stabilized"
    lin = CartPendulum(Params.preset("cartpole")).linearize()
    S = scipy.linalg.solve_continuous_are(lin.A, lin.B, np.diag(result.Q), np.array([[result.R]]))
    np.testing.assert_allclose(result.K, lin.B.T @ S / result.R, rtol=1e-8)
    np.testing.assert_array_equal(result.Q[[1, 3]], 1.0)  # the paper space: the positions only


@pytest.mark.slow
def test_batch_equal_tilt_of_a_triple_brackets_the_exact_one():
    """The batched bracket-and-bisect score of a triple's LQR is within the 1 ms hold's shift of
    the DOP853 bisection (every link at the same tilt)."""
    params = Params.preset("triple")
    objective = Objective("roa", params=params, u_max=80.0, t_final=6.0, tilts=np.deg2rad(np.arange(1, 21)))
    K = objective.design(np.array([[100.0, 1, 100, 1, 100, 1, 100, 1]]), np.array([0.1])).K
    batch = objective.batch_max_tilt_deg(K)[0]
    exact = objective.exact_max_tilt_deg(K, tol_deg=0.02)
    assert 5.0 < exact < 20.0  # bracketed inside the tilt set
    assert abs(batch - exact) < 0.15


def test_monte_carlo_of_a_triple_perturbs_every_link():
    params = Params.preset("triple")
    rows = sample_params(params, 200, 0.1, seed=1)
    assert rows.shape == (200, 18)
    base = np.array(params.as_tuple())
    varied = np.flatnonzero(np.ptp(rows, axis=0) > 0)
    names = [n for n in param_names(3) if n != "g" and base[param_names(3).index(n)] != 0]
    assert [param_names(3)[i] for i in varied] == names  # all but g (and the zero frictions)
    assert perturbed_names(2) == PERTURBED
    lin = CartPendulum(params).linearize()
    ctrl = LQR(lin, [100.0, 1, 100, 1, 100, 1, 100, 1], 0.1, x_ref=paper_setpoint(3))
    noise = (1e-5, 1e-5, 1e-5, 1e-5)
    mc = monte_carlo(params, ctrl, samples=8, spread=0.02, t_final=6.0, effects=RigEffects(noise_std=noise))
    assert mc.success.all() and mc.to_dict()["noise_std"] == list(noise)
    assert np.all(mc.settling_time < 6.0)
    quiet = monte_carlo(params, ctrl, samples=8, spread=0.02, t_final=6.0)
    assert np.all(quiet.settling_time != mc.settling_time)  # the noise reached every sample


@pytest.mark.parametrize(("preset", "n_links"), [("cartpole", 1), ("triple", 3)])
def test_tune_command_for_the_single_and_the_triple(tmp_path, capsys, preset, n_links):
    out = tmp_path / preset
    args = ["tune", "--preset", preset, "--population", "4", "--generations", "1", "--out", str(out)]
    assert main(args) == 0
    capsys.readouterr()
    result = json.loads((out / "result.json").read_text())
    assert len(result["Q"]) == 2 * n_links + 2 and np.shape(result["K"]) == (1, 2 * n_links + 2)
    assert result["paper_weights_nonlinear_status"] == {}  # Table V is the double's
    spec = read_toml(out / "tuned.toml", "tuned.toml")["controller"]
    assert len(spec["Q"]) == 2 * n_links + 2
