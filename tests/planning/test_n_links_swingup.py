"""Swing-up for any number of links: the CasADi model of N links, the planner, TVLQR and NMPC.

The single is Kelly's cart-pole (a point mass on a massless rod), the triple the ``triple`` preset.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from scipy.integrate import solve_ivp

from dipcontrol.model.chain import CartPendulum
from dipcontrol.model.params import Link, Params
from dipcontrol.planning.plan import PlanningError, hanging, named_state, plan_swingup
from dipcontrol.planning.strategy import winding_candidates, windings_to_try

pytest.importorskip("casadi")

#: Kelly (2017), "An introduction to trajectory optimization: how to do your own direct
#: collocation", SIAM Review 59(4), section 6: cart 1 kg, point mass 0.3 kg on a 0.5 m massless
#: rod, |u| <= 20 N, |x| <= 2 m, from hanging at x = 0 to upright at x = 1 m in T = 2 s.
KELLY = Params(M=1.0, g=9.81, links=(Link(m=0.3, L=0.5, l=0.5, J=0.0),))
FOUR = Params(M=1.0, g=9.81, links=tuple(Link.uniform_rod(0.1, 0.3, b=0.001 * i) for i in range(4)))
CHAINS = {1: Params.preset("cartpole"), 3: Params.preset("triple")}


def _casadi_jacobian(n_links: int, params: Params):
    import casadi as ca

    from dipcontrol.model.casadi_model import dynamics_function

    x, u = ca.SX.sym("x", 2 * n_links + 2), ca.SX.sym("u")
    f = dynamics_function(n_links)(x, u, ca.DM(params.as_tuple()))
    return ca.Function("chain_jacobian", [x, u], [f, ca.jacobian(f, x), ca.jacobian(f, u)])


def _check_casadi_model(params: Params, rng) -> None:
    n = params.n_links
    plant = CartPendulum(params)
    scale = np.array([1.0, 3.0, *(7.0, 10.0) * n])
    X = rng.uniform(-1, 1, (50, 2 * n + 2)) * scale
    U = rng.uniform(-60, 60, 50)
    want = plant.dynamics(X, U)
    jac = _casadi_jacobian(n, params)
    for x, u, w in zip(X, U, want, strict=True):
        f, A, B = (np.array(m) for m in jac(x, u))
        # both solve M(q) qdd = F: agreement to 1e-12 of the solve's own scale |M^-1| |F|, or to its
        # rounding bound eps cond(M) when M is worse conditioned
        mm = plant.mass_matrix(x[0::2])
        rel = max(1e-12, 10 * np.finfo(float).eps * np.linalg.cond(mm))
        scale = max(1.0, np.abs(w).max(), (np.abs(np.linalg.inv(mm)) @ np.abs(plant.forcing(x, u))).max())
        assert np.abs(f.ravel() - w).max() <= rel * scale
        lin = plant.linearize(x, u)
        assert np.abs(A - lin.A).max() <= 10 * rel * max(1.0, np.abs(lin.A).max())
        assert np.abs(B - lin.B).max() <= 10 * rel * max(1.0, np.abs(lin.B).max())


@pytest.mark.parametrize("n_links", [1, pytest.param(3, marks=pytest.mark.slow)])
def test_casadi_model_of_n_links_equals_the_closed_form(n_links, rng):
    """CasADi's dynamics (from derive(N)) equal CartPendulum.dynamics, and its Jacobians linearize."""
    _check_casadi_model(CHAINS[n_links], rng)


@pytest.mark.slow
def test_casadi_model_of_four_links_with_friction(rng):
    """derive(4) with friction, through CasADi, equals the closed form (the model's check at N = 4)."""
    _check_casadi_model(FOUR, rng)


def test_the_double_keeps_its_generated_casadi_model():
    from dipcontrol.model.casadi_model import dynamics_function

    assert dynamics_function().name() == "dip_dynamics" and dynamics_function(2) is dynamics_function()
    assert dynamics_function(1).name() == "chain1_dynamics"


# --- windings and start states ------------------------------------------------------------


def test_windings_per_link_and_their_mirror_pairs():
    down = named_state(hanging(3), "x0", 3)
    np.testing.assert_array_equal(down, [0, 0, np.pi, 0, np.pi, 0, np.pi, 0])
    cands = winding_candidates(down, np.zeros(8))
    assert len(cands) == 8 and set(cands) == {(a, b, c) for a in (0, 1) for b in (0, 1) for c in (0, 1)}
    reps = windings_to_try(down, np.zeros(8))
    # the mirror of k from theta0 = pi is 1 - k on every link: one of each pair
    assert len(reps) == 4 and {tuple(1 - k for k in w) for w in reps} == set(cands) - set(reps)
    assert hanging(1) == "down" and hanging(2) == "down-down"


def test_bad_requests_for_n_links_are_one_line_errors():
    with pytest.raises(PlanningError, match="3 whole numbers"):
        plan_swingup(CHAINS[3], T=1.5, windings=(0, 1))
    with pytest.raises(PlanningError, match="8 finite numbers"):
        plan_swingup(CHAINS[3], x0=[0.0] * 6)
    with pytest.raises(PlanningError, match="unknown start state"):
        plan_swingup(CHAINS[3], x0="down-down")


# --- the single: Kelly's cart-pole ----------------------------------------------------------


@pytest.fixture(scope="module")
def kelly():
    """Kelly's problem as stated (no margins): T = 2 s, to upright at x = 1 m, mesh to 1e-3."""
    return plan_swingup(
        KELLY,
        x_goal=[1.0, 0.0, 0.0, 0.0],
        u_max=20.0,
        x_max=2.0,
        T=2.0,
        N=30,
        starts=1,
        u_margin=0.0,
        x_margin=0.0,
        mesh_tol=1e-3,
    )


def test_kelly_cartpole_plan_meets_the_problem(kelly):
    plan = kelly
    assert abs(plan.T - 2.0) < 1e-12 and plan.stats.converged
    np.testing.assert_allclose(plan.x[0], [0, 0, np.pi, 0], atol=1e-9)
    np.testing.assert_allclose(plan.x_goal, [1.0, 0, 2 * np.pi * plan.windings[0], 0], atol=1e-9)
    assert plan.max_abs_u <= 20.0 + 1e-6 and plan.max_abs_x <= 2.0 + 1e-6
    # the collocation equations hold on the NumPy model (independent of CasADi)
    assert np.abs(plan.defects()).max() < 1e-7
    assert plan.mesh_error <= 1e-3 and plan.stats.mesh_error == pytest.approx(plan.mesh_error)


def test_interval_errors_agree_with_a_second_integrator(kelly):
    """Row k of the mesh check equals Radau's integration of interval k under the plan's force."""
    plan = kelly
    plant = CartPendulum(plan.params)
    errors = plan.interval_errors()
    h = plan.T / plan.N
    for k in (0, plan.N // 2, plan.N - 1):
        t0 = k * h
        sol = solve_ivp(
            lambda t, x: plant.dynamics(x, float(plan.force_at(t))),
            (t0, t0 + h),
            plan.x[k],
            method="Radau",
            rtol=1e-12,
            atol=1e-12,
        )
        np.testing.assert_allclose(sol.y[:, -1] - plan.x[k + 1], errors[k], atol=1e-9)


def test_interval_errors_fall_at_fourth_order_or_faster():
    """Halving h divides the largest interval error by at least 2^4 / 2 (Hermite-Simpson)."""
    coarse, fine = (
        plan_swingup(KELLY, u_max=20.0, x_max=2.0, T=2.0, N=N, starts=1, windings=(0,)) for N in (20, 40)
    )
    assert coarse.mesh_error / fine.mesh_error >= 8.0


def test_cartpole_swingup_is_caught_by_tvlqr_within_the_limits():
    """The cartpole preset from hanging under 20 N / 0.5 m: a 1.6 s plan, caught by its TVLQR."""
    plan = plan_swingup(CHAINS[1], T=1.6, N=40, starts=1, mesh_tol=1e-3)
    traj = plan.simulate()
    assert traj.status == "stabilized"
    assert np.abs(traj.u).max() <= 20.0 + 1e-9 and np.abs(traj.x[:, 0]).max() <= 0.5
    assert plan.controller().K.shape == (plan.controller().t.size, 1, 4)


# --- TVLQR and NMPC for the triple -----------------------------------------------------------


def test_tvlqr_of_the_triple_converges_to_the_upright_lqr():
    """Along a plan at rest upright, backwards from Qf = 10 Q, K(0) is the LQR gain of Q, R
    (SciPy's continuous algebraic Riccati equation)."""
    from dipcontrol.control.tvlqr import default_q, tvlqr

    params = CHAINS[3]
    lin = CartPendulum(params).linearize()
    Q, R = np.diag(default_q(3)), 0.5
    ctrl = tvlqr(
        params, lambda t: np.zeros((np.size(t), 8)), lambda t: np.zeros(np.size(t)), 6.0, Qf=10 * Q, dt=0.002
    )
    S = scipy.linalg.solve_continuous_are(lin.A, lin.B, Q, np.array([[R]]))
    K = lin.B.T @ S / R
    np.testing.assert_allclose(ctrl.K[0, 0], K[0], rtol=1e-6)
    assert not np.allclose(ctrl.K[-1, 0], K[0], rtol=1e-3)  # it did start elsewhere


@pytest.mark.slow
def test_nmpc_of_the_triple_first_move_equals_the_dlqr():
    """Unconstrained near upright, the triple's NMPC's first force is -K x0 of the DLQR of the
    same Q, R, Ts (SciPy's discrete Riccati equation on the zero-order-hold model)."""
    from dipcontrol.control.nmpc import NMPC
    from dipcontrol.control.nmpc_config import default_q

    params, Ts = CHAINS[3], 0.02
    ctrl = NMPC(params, horizon=40, sample_time=Ts, u_max=None, x_max=None, max_iter_cold=30, tol=1e-12)
    lin = CartPendulum(params).linearize()
    Ad, Bd, *_ = scipy.signal.cont2discrete((lin.A, lin.B, lin.C, lin.D), Ts)
    Q, R = np.diag(default_q(3)), 0.05
    P = scipy.linalg.solve_discrete_are(Ad, Bd, Q, np.array([[R]]))
    K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    x0 = np.array([0.01, -0.02, 0.002, 0.01, -0.001, 0.005, 0.002, -0.003])
    u, expected = ctrl(0.0, x0), float(-K[0] @ x0)
    assert abs(u - expected) <= 1e-4 * abs(expected)
    assert not ctrl.stats.fallback[0]


@pytest.mark.slow
def test_triple_swingup_at_80_newtons_on_a_fine_mesh_is_caught():
    """The triple at 80 N on |x| <= 0.5 m in 1.2 s: the mesh refined until integrating the plan
    interval by interval agrees to 1e-3, then caught by its TVLQR in simulate (DOP853)."""
    plan = plan_swingup(
        CHAINS[3], u_max=80.0, x_max=0.5, T=1.2, N=80, starts=1, windings=(0, 1, 0), mesh_tol=1e-3
    )
    assert plan.T <= 1.2 + 1e-9 and plan.N > 80
    assert np.abs(plan.interval_errors()).max() <= 1e-3
    assert plan.max_abs_u <= 72.0 + 1e-6 and plan.max_abs_x <= 0.45 + 1e-6
    traj = plan.simulate()
    assert traj.status == "stabilized"
    assert np.abs(traj.u).max() <= 80.0 + 1e-9 and np.abs(traj.x[:, 0]).max() <= 0.5
    np.testing.assert_allclose(traj.x[-1], plan.x_goal, atol=0.02)


@pytest.mark.slow
def test_triple_swingup_at_40_newtons_by_force_continuation_is_caught_within_1_4_s():
    """Issue 18's 40 N goal: the shortest plan at 80 N carried down 70, 60, 50 to 40 N
    (margins 5 cm and 4 N) is at most 1.4 s, on a mesh that integrates to 1e-3 per interval,
    and caught by its TVLQR in simulate (DOP853) within |u| <= 40 N, |x| <= 0.5 m."""
    plan = plan_swingup(
        CHAINS[3],
        u_max=40.0,
        x_max=0.5,
        N=80,
        starts=1,
        windings=(0, 1, 0),
        mesh_tol=1e-3,
        force_continuation=(80.0, 70.0, 60.0, 50.0),
    )
    assert plan.T <= 1.4 and [f for f, _ in plan.stats.force_steps] == [70.0, 60.0, 50.0, 40.0]
    assert np.abs(plan.interval_errors()).max() <= 1e-3
    assert plan.max_abs_u <= 36.0 + 1e-6 and plan.max_abs_x <= 0.45 + 1e-6
    traj = plan.simulate()
    assert traj.status == "stabilized"
    assert np.abs(traj.u).max() <= 40.0 + 1e-9 and np.abs(traj.x[:, 0]).max() <= 0.5
    np.testing.assert_allclose(traj.x[-1], plan.x_goal, atol=0.02)


def test_a_force_continuation_must_descend_to_u_max_with_t_free():
    for ladder, T in (((30.0,), None), ((80.0, 90.0), None), ((80.0,), 2.0)):
        with pytest.raises(PlanningError, match="force_continuation takes force limits above"):
            plan_swingup(CHAINS[1], u_max=40.0, T=T, force_continuation=ladder)


# --- the command: its folder is physical (MuJoCo replays trajectory.csv) ----------------------


def _mujoco_replay_errors(folder, params: Params, substeps: int = 20) -> np.ndarray:
    """From each recorded state, MuJoCo (to_mjcf, RK4) driven by the recorded force (linear
    between records) to the next record: the largest angle error (rad) per step."""
    mujoco = pytest.importorskip("mujoco", reason="the mujoco extra is not installed")
    from dipcontrol.interop.mujoco import to_mjcf

    rec = np.genfromtxt(folder / "trajectory.csv", delimiter=",", names=True)
    t, u = rec["t"], rec["u"]
    X = np.column_stack([rec[name] for name in rec.dtype.names[1:-1]])
    model = mujoco.MjModel.from_xml_string(to_mjcf(params))
    data = mujoco.MjData(model)
    errors = []
    try:
        for k in range(t.size - 1):
            dt = t[k + 1] - t[k]
            model.opt.timestep = dt / substeps
            th, w = X[k, 2::2], X[k, 3::2]
            data.qpos[:] = np.r_[X[k, 0], th[0], np.diff(th)]  # hinge i > 1 relative to link i - 1
            data.qvel[:] = np.r_[X[k, 1], w[0], np.diff(w)]
            data.time = 0.0

            def force(m, d, k=k, dt=dt):
                d.qfrc_applied[0] = u[k] + (u[k + 1] - u[k]) * d.time / dt

            mujoco.set_mjcb_control(force)
            for _ in range(substeps):
                mujoco.mj_step(model, data)
            errors.append(np.abs(np.cumsum(data.qpos[1:]) - X[k + 1, 2::2]).max())
    finally:
        mujoco.set_mjcb_control(None)
    return np.array(errors)


def _swingup_folder(tmp_path, capsys, *args: str):
    import json

    from dipcontrol import cli

    out = tmp_path / "swingup"
    code = cli.main(["swingup", *args, "--no-animation", "--json", "--out", str(out)])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0
    return out, summary


def test_cli_swingup_of_the_cartpole_is_caught_and_physical(tmp_path, capsys):
    out, summary = _swingup_folder(tmp_path, capsys, "--preset", "cartpole", "--T", "2.0", "--starts", "1")
    assert summary["status"] == "stabilized" and abs(summary["plan"]["T"] - 2.0) < 1e-12
    assert summary["max_abs_u"] <= 20.0 + 1e-9 and summary["max_abs_x"] <= 0.5
    header = (out / "plan.csv").read_text().splitlines()[0]
    assert header == "t,x,xdot,theta1,theta1dot,u"
    assert np.median(_mujoco_replay_errors(out, Params.preset("cartpole"))) <= 2e-6


@pytest.mark.slow
def test_cli_swingup_of_the_triple_at_80_newtons_is_caught_and_physical(tmp_path, capsys):
    args = (
        "--preset",
        "triple",
        "--u-max",
        "80",
        "--x-max",
        "0.5",
        "--T",
        "1.4",
        "--starts",
        "1",
        "--N",
        "80",
    )
    out, summary = _swingup_folder(tmp_path, capsys, *args)
    assert summary["status"] == "stabilized" and len(summary["plan"]["windings"]) == 3
    assert summary["max_abs_u"] <= 80.0 + 1e-9 and summary["max_abs_x"] <= 0.5
    assert "theta3dot" in (out / "plan.csv").read_text().splitlines()[0]
    assert np.median(_mujoco_replay_errors(out, Params.preset("triple"))) <= 2e-6


def test_the_minimum_time_shortening_keeps_a_feasible_plan():
    """``shorten`` (the min-time NLP, then least effort at the T found) ends below the T it
    started from, on a plan that meets the collocation equations and the limits it was given."""
    from dipcontrol.planning.collocation import CollocationProblem, initial_guess, solve_collocation
    from dipcontrol.planning.strategy import goal_state, shorten

    p = CHAINS[1]
    x0, xg = named_state(hanging(1), "x0", 1), goal_state(named_state("upright", "xg", 1), (0,))
    req = CollocationProblem(p, x0, 40, 18.0, 20.0, 0.45, None, 1e-8, 300)
    res = solve_collocation(req, xg, 3.0, initial_guess(x0, xg, 3.0, 40, None, 0.45))
    assert res.ok
    T, short, used = shorten(req, xg, 3.0, res, 0.8, 0.01)
    assert short.ok and T < 2.9 and used >= 2
    x, _, u, um = short.parts
    assert np.abs(np.r_[u, um]).max() <= 18.0 + 1e-6 and np.abs(x[:, 0]).max() <= 0.45 + 1e-6
    h = T / 40
    f = CartPendulum(p).dynamics(x, u)
    fm = CartPendulum(p).dynamics(short.parts[1], um)
    simpson = x[1:] - x[:-1] - h / 6 * (f[:-1] + 4 * fm + f[1:])
    assert np.abs(simpson).max() < 1e-6


def test_swingup_defaults_per_number_of_links():
    """The double keeps its defaults (no refinement, 50 intervals); other chains refine to 1e-3,
    and three links or more search on 80 intervals unless N is given."""
    from dipcontrol.workflows.swingup import swingup_options

    _, double = swingup_options(None, Params(), {})
    _, single = swingup_options(None, Params.preset("cartpole"), {})
    _, triple = swingup_options(None, Params.preset("triple"), {})
    _, given = swingup_options(None, Params.preset("triple"), {"N": 40, "mesh_tol": 1e-2})
    assert (double["N"], double["mesh_tol"], double["from"]) == (50, None, "down-down")
    assert (single["N"], single["mesh_tol"]) == (50, 1e-3)
    assert (triple["N"], triple["mesh_tol"], triple["from"]) == (80, 1e-3, hanging(3))
    assert (given["N"], given["mesh_tol"]) == (40, 1e-2)
