"""Swing-up: the CasADi model, the collocation planner, TVLQR tracking and the closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from dipcontrol import DoublePendulumCart, Params

PLANTS = {
    "habib-ayankoso": Params.preset("habib-ayankoso"),
    "uniform-rods": Params.preset("uniform-rods"),
    "friction": Params(M=1.2, m1=0.4, m2=0.25, b0=0.5, b1=0.01, b2=0.02),
}


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_casadi_model_equals_dynamics(name, rng):
    """The CasADi expressions (generated from the same derivation) equal ``dynamics`` to 1e-12."""
    from dipcontrol.model.casadi_model import dynamics_function

    params = PLANTS[name]
    plant = DoublePendulumCart(params)
    X = rng.uniform(-1, 1, (300, 6)) * [1, 3, 7, 10, 7, 10]
    U = rng.uniform(-60, 60, 300)
    want = plant.dynamics(X, U)
    got = np.array(dynamics_function().map(300)(X.T, U[None], np.array(params.as_tuple())[:, None])).T
    assert np.abs(got - want).max() <= 1e-12 * max(1.0, np.abs(want).max())


def test_casadi_jacobian_equals_linearize(rng):
    """CasADi's derivative of the generated model equals the exact Jacobians of ``linearize``."""
    import casadi as ca

    from dipcontrol.model.casadi_model import dynamics_function

    params = PLANTS["friction"]
    plant = DoublePendulumCart(params)
    x, u = ca.SX.sym("x", 6), ca.SX.sym("u")
    f = dynamics_function()(x, u, ca.DM(params.as_tuple()))
    jac = ca.Function("dip_jacobian", [x, u], [ca.jacobian(f, x), ca.jacobian(f, u)])
    for _ in range(5):
        x0, u0 = rng.uniform(-2, 2, 6), float(rng.uniform(-20, 20))
        A, B = (np.array(m) for m in jac(x0, u0))
        lin = plant.linearize(x0, u0)
        assert np.allclose(A, lin.A, rtol=1e-10, atol=1e-10)
        assert np.allclose(B, lin.B, rtol=1e-10, atol=1e-10)


def test_import_dipcontrol_does_not_import_casadi():
    import subprocess
    import sys

    code = "import sys, dipcontrol; from dipcontrol import control, sim; print('casadi' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# --- the planner ------------------------------------------------------------------------

from dipcontrol.control.state_feedback import LQR  # noqa: E402
from dipcontrol.planning.plan import PlanningError, plan_swingup, winding_candidates  # noqa: E402
from dipcontrol.sim import RigEffects  # noqa: E402

U_MAX, X_MAX = 20.0, 0.5


@pytest.fixture(scope="module")
def plan():
    """A 1.6 s swing-up of the paper's plant from down-down (2 starts per mirror pair of windings)."""
    return plan_swingup(Params.preset("habib-ayankoso"), T=1.6, N=40, starts=2, u_max=U_MAX, x_max=X_MAX)


@pytest.fixture(scope="module")
def rods_plan():
    return plan_swingup(
        Params.preset("uniform-rods"), T=1.6, N=40, starts=1, windings=(0, 1), u_max=U_MAX, x_max=X_MAX
    )


def test_windings_and_their_mirror_pairs():
    down = np.array([0, 0, np.pi, 0, np.pi, 0.0])
    assert winding_candidates(down, np.zeros(6)) == [(0, 0), (0, 1), (1, 0), (1, 1)]
    tilt = np.array([0, 0, 0.5, 0, 0.5, 0.0])
    assert winding_candidates(tilt, np.zeros(6)) == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert winding_candidates(np.zeros(6), np.zeros(6)) == [(0, 0)]


def test_plan_meets_collocation_limits_and_ends(plan):
    """Defects recomputed with the NumPy model are at the solver tolerance; limits and ends hold."""
    assert plan.stats.converged
    assert abs(plan.T - 1.6) < 1e-12
    assert np.abs(plan.defects()).max() < 1e-7
    assert plan.max_abs_u <= U_MAX - plan.u_margin + 1e-6
    assert plan.max_abs_x <= X_MAX - plan.x_margin + 1e-6
    assert np.allclose(plan.x0, [0, 0, np.pi, 0, np.pi, 0], atol=1e-9)
    turns = np.array([0, 0, plan.windings[0], 0, plan.windings[1], 0]) * 2 * np.pi
    assert np.allclose(plan.x_goal, turns, atol=1e-9)
    assert plan.u[-1] == 0.0
    # the dense interpolant passes through the knots and the midpoints
    h = plan.T / plan.N
    assert np.allclose(plan.state_at(plan.t), plan.x, atol=1e-12)
    assert np.allclose(plan.state_at(plan.t[:-1] + h / 2), plan.x_mid, atol=1e-9)
    assert np.allclose(plan.force_at(plan.t[:-1] + h / 2), plan.u_mid, atol=1e-12)


def test_open_loop_replay_follows_the_plan(plan):
    """The plan's own force on the nonlinear plant (DOP853) stays on the plan for the first 0.3 s."""
    run = plan.simulate(controller=plan.open_loop(), t_final=0.3, x_max=None)
    err = np.abs(run.x - plan.state_at(run.t))
    assert err[:, [0, 2, 4]].max() < 2e-3 and err.max() < 2e-2


def test_tvlqr_ends_in_the_upright_lqr_without_a_jump(plan, paper_plant):
    ctrl = plan.controller()
    lqr = LQR(paper_plant.linearize(), np.diag([100.0, 1, 200, 1, 200, 1]), 0.5)  # the defaults, typed
    assert np.allclose(ctrl.S[-1], lqr.S, rtol=1e-9, atol=1e-9)
    assert np.allclose(ctrl.K[-1], lqr.K, rtol=1e-9, atol=1e-9)
    assert ctrl.u_ff[-1] == 0.0 and np.allclose(ctrl.x_ref, plan.x_goal)
    x = plan.x_goal + np.array([0.01, 0.02, -0.01, 0.03, 0.02, -0.01])
    T = plan.T
    forces = [ctrl(t, x) for t in (T - 1e-9, T, T + 1e-9, T + 5.0)]
    assert np.allclose(forces, lqr.with_setpoint(plan.x_goal)(0.0, x), atol=1e-5)


def test_riccati_of_a_resting_reference_stays_at_the_care_solution(paper_plant):
    """Integrating the Riccati ODE along upright rest must stay at its fixed point, the CARE's S."""
    from dipcontrol.control.tvlqr import tvlqr

    ctrl = tvlqr(
        paper_plant.params, lambda t: np.zeros((np.size(t), 6)), lambda t: np.zeros(np.size(t)), 1.0, dt=0.01
    )
    lqr = LQR(paper_plant.linearize(), np.diag([100.0, 1, 200, 1, 200, 1]), 0.5)
    assert np.abs(ctrl.S - lqr.S).max() < 1e-6 * np.abs(lqr.S).max()


def _check_swingup(run, goal):
    assert run.status == "stabilized", run.message
    assert np.abs(run.u).max() <= U_MAX + 1e-9
    assert np.abs(run.x[:, 0]).max() <= X_MAX
    assert np.allclose(run.x[-1], goal, atol=0.01)


def test_closed_loop_swings_up_and_stabilises_the_paper_plant(plan):
    _check_swingup(plan.simulate(), plan.x_goal)


def test_closed_loop_swings_up_uniform_rods(rods_plan):
    _check_swingup(rods_plan.simulate(), rods_plan.x_goal)


def test_closed_loop_in_the_sampled_rig_loop_at_200_hz(plan):
    _check_swingup(plan.simulate(effects=RigEffects(sample_time=0.005)), plan.x_goal)


def test_seeded_plans_are_deterministic():
    rods = Params.preset("uniform-rods")
    a = plan_swingup(rods, T=1.8, N=30, starts=2, windings=(0, 1), seed=3)
    b = plan_swingup(rods, T=1.8, N=30, starts=2, windings=(0, 1), seed=3)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u) and a.windings == b.windings


def test_a_force_too_small_is_one_clear_error():
    with pytest.raises(PlanningError, match=r"no plan of T = 1\.5 s within \|u\| <= 1\.8 N"):
        plan_swingup(T=1.5, N=30, starts=1, windings=(0, 1), u_max=2.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"u_max": -1.0}, "u_max must be"),
        ({"x0": "sideways"}, "unknown start state"),
        ({"x_goal": [0, 1, 0, 0, 0, 0]}, "at rest"),
        ({"u_margin": 25.0}, "u_margin must be in"),
        ({"N": 10_000}, "collocation intervals"),
    ],
)
def test_bad_requests_raise(kwargs, match):
    with pytest.raises(PlanningError, match=match):
        plan_swingup(**kwargs)


# --- dipcontrol swingup ---------------------------------------------------------------------


def test_cli_swingup_writes_its_folder_and_limits_hold_on_the_csv(tmp_path, capsys):
    import json

    from dipcontrol import cli

    out = tmp_path / "swing"
    code = cli.main(
        [
            "swingup",
            "--preset",
            "uniform-rods",
            "--T",
            "1.8",
            "--N",
            "40",
            "--starts",
            "1",
            "--json",
            "--no-animation",
            "--out",
            str(out),
        ]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    d = json.loads(captured.out)
    assert {
        "plan",
        "status",
        "t_caught",
        "max_abs_u",
        "max_abs_x",
        "final_state",
        "tracker",
        "seconds",
        "out_dir",
    } <= set(d)
    assert d["status"] == "stabilized" and d["plan"]["T"] == 1.8
    assert sorted(p.name for p in out.iterdir()) == [
        "metrics.json",
        "plan.csv",
        "report.html",
        "scenario.toml",
        "states.png",
        "swingup.png",
        "trajectory.csv",
    ]
    traj = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    assert np.abs(traj["u"]).max() <= 20.0 + 1e-9 and np.abs(traj["x"]).max() <= 0.5
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == d["status"] and "closed_loop" in metrics


def test_cli_swingup_infeasible_is_one_line_exit_2_nothing_written(tmp_path, capsys):
    from dipcontrol import cli

    out = tmp_path / "never"
    code = cli.main(
        ["swingup", "--T", "1.5", "--u-max", "2", "--N", "30", "--starts", "1", "--out", str(out)]
    )
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: no plan of T = 1.5 s within |u| <= 1.8 N")
    assert err.count("\n") == 1 and not out.exists()
