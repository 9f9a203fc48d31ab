"""The run path for N links (issue 18): control, estimation, simulate, metrics, plots, the
animation, the report and the commands, for the single cart-pole and the triple.

Expected values come from elsewhere: python-control's ``lqr`` / ``dlqr`` / ``lqe``, the matrix
exponential of the closed loop, energy conservation, the rod on a cart in closed form, and link
positions summed by hand from the angles.
"""

from __future__ import annotations

import json

import control
import numpy as np
import pytest
import scipy.linalg

from dipcontrol import Params
from dipcontrol.cli import main
from dipcontrol.control import DLQR, LQR, OpenLoop, PolePlacement
from dipcontrol.control.presets import controller_preset, paper_setpoint, paper_x0, preset_weights
from dipcontrol.errors import ConfigError
from dipcontrol.estimation import (
    LQG,
    DiscreteKalmanFilter,
    ExtendedKalmanFilter,
    KalmanFilter,
    OutputFeedback,
)
from dipcontrol.io.scenario import Scenario
from dipcontrol.model import CartPendulum, plant_for
from dipcontrol.sim import RigEffects, simulate
from dipcontrol.sim.outcome import classify

NAMES = ("cartpole", "triple")
NO_MEDIA = ["--no-plots", "--no-animation", "--no-report"]


def chain(name: str) -> tuple[Params, CartPendulum, int]:
    p = Params.preset(name)
    return p, plant_for(p), p.n_links


def tilt(n: int, deg: float = 3.0) -> np.ndarray:
    """Link 1 tilted by ``deg``, the rest upright, at rest (2N+2,)."""
    x0 = np.zeros(2 * n + 2)
    x0[2] = np.deg2rad(deg)
    return x0


def drawn_points(params: Params, x: np.ndarray) -> np.ndarray:
    """Hinges from the cart up and the tip, (N+1, 2), summed by hand from the angles."""
    th = x[2::2]
    pts = [(x[0], 0.0)]
    for k, a in zip(params.links, th, strict=True):
        pts.append((pts[-1][0] + k.L * np.sin(a), pts[-1][1] + k.L * np.cos(a)))
    return np.array(pts)


# ---------------------------------------------------------------- control
@pytest.mark.parametrize("name", NAMES)
def test_lqr_balances_from_a_small_tilt(name):
    p, plant, n = chain(name)
    lqr = LQR(plant.linearize(), np.ones(2 * n + 2), 1.0, x_ref=paper_setpoint(n))
    traj = simulate(plant, lqr, tilt(n), 10.0)
    assert traj.status == "stabilized", traj.message
    assert traj.x.shape[1] == 2 * n + 2 and traj.inputs["params"] == p.to_dict()
    assert np.abs(traj.x[-1] - paper_setpoint(n)).max() < 5e-3
    assert traj.y.shape == (len(traj.t), n + 1)


@pytest.mark.parametrize("name", NAMES)
def test_lqr_and_dlqr_equal_python_control_and_their_poles_eig_a_minus_bk(name):
    _, plant, n = chain(name)
    lin = plant.linearize()
    q = preset_weights("paper-q2", n)[0]
    lqr = LQR(lin, q, 1.0)
    K, _, E = control.lqr(lin.A, lin.B, np.diag(q), 1.0)
    np.testing.assert_allclose(lqr.K, K, rtol=1e-8, atol=1e-8 * np.abs(K).max())
    want = np.sort_complex(np.linalg.eigvals(lin.A - lin.B @ K))
    np.testing.assert_allclose(np.sort_complex(lqr.closed_loop_poles(lin)), want, rtol=1e-7)
    np.testing.assert_allclose(np.sort_complex(E), want, rtol=1e-7)
    dt = 0.01
    dlqr = DLQR(lin, q, 1.0, dt)
    sysd = control.c2d(control.ss(lin.A, lin.B, np.eye(2 * n + 2), 0), dt, method="zoh")
    Kd, _, Ed = control.dlqr(sysd.A, sysd.B, np.diag(q), 1.0)
    np.testing.assert_allclose(dlqr.K, Kd, rtol=1e-7, atol=1e-7 * np.abs(Kd).max())
    np.testing.assert_allclose(np.sort_complex(dlqr.poles), np.sort_complex(Ed), rtol=1e-7)


def test_pole_placement_places_the_triples_poles():
    _, plant, n = chain("triple")
    want = -np.arange(2, 2 + 2 * n + 2, dtype=float)
    pp = PolePlacement(plant.linearize(), want, method="place")
    np.testing.assert_allclose(np.sort(pp.poles.real), np.sort(want), rtol=1e-6)


def test_linear_closed_loop_equals_the_matrix_exponential():
    _, plant, n = chain("triple")
    lin = plant.linearize()
    lqr = LQR(lin, np.ones(2 * n + 2), 1.0)
    x0 = tilt(n, 1.0)
    traj = simulate(lin, lqr, x0, 2.0, dt_out=0.5, rtol=1e-12, atol=1e-14)
    closed = lin.A - lin.B @ lqr.K
    for t, x in zip(traj.t, traj.x, strict=True):
        np.testing.assert_allclose(x, scipy.linalg.expm(closed * t) @ x0, atol=1e-9)


def test_presets_carry_over_per_link_and_the_doubles_designs_refuse():
    assert preset_weights("report", 2) == ([10, 1, 100, 50, 1000, 1000], 0.01)
    assert preset_weights("report", 1) == ([10, 1, 100, 50], 0.01)
    assert preset_weights("report", 3)[0] == [10, 1, 100, 50, 1000, 1000, 1000, 1000]
    assert preset_weights("paper-q3", 3)[0] == [1e4, 1, 1e-3, 1, 1e-3, 1, 1e-3, 1]
    lin = chain("triple")[1].linearize()
    for name in ("paper-ga", "paper-pso", "paper-poles"):
        with pytest.raises(ConfigError, match=rf"^controller preset '{name}' is a design of the double") as e:
            controller_preset(name, lin)
        assert "\n" not in str(e.value)
    np.testing.assert_array_equal(paper_x0(3)[2::2], np.deg2rad(5.0))


# ---------------------------------------------------------------- simulate
@pytest.mark.parametrize("name", NAMES)
def test_passive_run_keeps_its_energy(name):
    _, plant, n = chain(name)
    x0 = tilt(n, 40.0)
    x0[3] = 1.0
    traj = simulate(
        plant, OpenLoop(), x0, 2.0, x_ref=np.zeros(2 * n + 2), fall_angle=None, rtol=1e-11, atol=1e-12
    )
    e = plant.energy(traj.x).total
    assert traj.status in ("not_settled", "stabilized")
    assert np.abs(e - e[0]).max() < 1e-8 * max(1.0, abs(e[0]))


def test_fixed_step_loop_equals_dop853_for_the_triple():
    _, plant, n = chain("triple")
    dlqr = DLQR(plant.linearize(), np.ones(2 * n + 2), 1.0, 0.01)  # the same hold on both paths
    exact = simulate(plant, dlqr, tilt(n), 1.0, rtol=1e-12, atol=1e-13).x[-1]
    rk4 = simulate(plant, dlqr, tilt(n), 1.0, method="rk4", dt=1e-3).x[-1]
    assert np.abs(rk4 - exact).max() < 1e-8


def test_a_fall_names_the_link_and_every_link_has_an_event():
    _, plant, n = chain("triple")
    x0 = np.zeros(2 * n + 2)
    x0[6] = 0.3  # only the top link tilted: the top link falls first
    traj = simulate(plant, OpenLoop(), x0, 5.0, x_ref=np.zeros(2 * n + 2), fall_angle=0.6)
    assert traj.status == "fell" and np.isfinite(traj.t_event)
    tilts = np.abs(traj.x[-1, 2::2])
    assert tilts.max() == pytest.approx(0.6, rel=1e-6)
    assert f"link {int(np.argmax(tilts)) + 1} passed" in traj.message
    state = np.zeros(8)
    state[4] = 2.0
    assert classify(state, 1.5, None)[1].startswith("link 2 passed")


def test_mismatched_sizes_are_one_line_errors():
    _, plant, n = chain("triple")
    double_lqr = LQR(plant_for(Params()).linearize(), np.ones(6), 1.0)
    cases = (
        (lambda: simulate(plant, double_lqr, tilt(n), 1.0), "drives to a set-point of 6 entries"),
        (lambda: simulate(plant, OpenLoop(), tilt(n)[:6], 1.0), "x0 must have 8 entries"),
        (
            lambda: simulate(
                plant,
                LQR(plant.linearize(), np.ones(8), 1.0),
                tilt(n),
                1.0,
                effects=RigEffects(noise_std=(1e-4, 1e-3, 1e-3)),
            ),
            "noise_std has 3 entries but the plant measures 4 outputs",
        ),
    )
    for call, message in cases:
        with pytest.raises(ConfigError, match=message) as e:
            call()
        assert "\n" not in str(e.value)


# ---------------------------------------------------------------- estimation
def test_kalman_filter_of_the_triple_equals_lqe_and_its_estimate_converges():
    _, plant, n = chain("triple")
    lin = plant.linearize()
    W, V = np.full(2 * n + 2, 1e-3), np.full(n + 1, 1e-6)
    kf = KalmanFilter(lin, W, V)
    L, _, _ = control.lqe(lin.A, np.eye(2 * n + 2), lin.C, np.diag(W), np.diag(V))
    np.testing.assert_allclose(kf.L, L, rtol=1e-6, atol=1e-6 * np.abs(L).max())
    # the discrete filter from a wrong estimate: the error decays; the true plant by DOP853
    dt = 0.01
    dkf = DiscreteKalmanFilter(lin, W * dt, V, dt)
    x = tilt(n, 1.0)
    x_pred = np.zeros(2 * n + 2)
    errors = []
    for _ in range(300):
        x_filt = dkf.update(x_pred, lin.C @ x)
        errors.append(np.abs(x_filt - x).max())
        x = scipy.linalg.expm(lin.A * dt) @ x
        x_pred = dkf.predict(x_filt, 0.0)
    assert errors[-1] < 1e-6 * errors[0]


def test_lqg_and_ekf_balance_the_triple_on_noisy_sensors():
    p, plant, n = chain("triple")
    lin = plant.linearize()
    dt, std = 0.005, np.array([1e-4, 5e-4, 5e-4, 5e-4])
    dlqr = DLQR(lin, preset_weights("paper-q2", n)[0], 1.0, dt)
    effects = RigEffects(noise_std=tuple(std), seed=2)
    W = np.tile([1e-8, 1e-2], n + 1) * dt
    lqg = LQG(dlqr, DiscreteKalmanFilter(lin, W, std**2, dt))
    ekf = OutputFeedback(dlqr, ExtendedKalmanFilter(p, std**2, dt))
    differencing = np.sqrt(2) * std[1] / dt  # std of a rate from two noisy angle samples (rad/s)
    for ctrl in (lqg, ekf):
        traj = simulate(plant, ctrl, tilt(n), 5.0, effects=effects)
        late = traj.t > 2.0
        assert traj.status != "fell" and np.abs(traj.x[late, 2::2]).max() < np.deg2rad(1.0)
        # the filters estimate the rates far better than one differenced sample could
        assert np.abs(traj.x_est[late, 3::2] - traj.x[late, 3::2]).max() < 0.6 * differencing


# ---------------------------------------------------------------- plots and animation
def test_animation_draws_every_link_where_the_angles_put_it():
    from dipcontrol.viz.animation import Animator

    p, plant, n = chain("triple")
    lqr = LQR(plant.linearize(), np.ones(2 * n + 2), 1.0)
    traj = simulate(plant, lqr, tilt(n, 10.0), 1.0, x_max=0.8)
    anim = Animator(traj, plant, fps=10, dpi=40)
    for k in (0, anim.n_frames - 1):
        t = anim.frame_times()[k]
        x = np.array([np.interp(t, traj.t, traj.x[:, c]) for c in range(2 * n + 2)])
        want = drawn_points(p, x)
        data = anim.frame_data(k)
        links = [data[f"link{i}"] for i in range(1, n + 1)]
        assert "link4" not in data
        for i, seg in enumerate(links):
            np.testing.assert_allclose(seg, want[i : i + 2], atol=1e-12)
        np.testing.assert_allclose(data["hinges"], want[:-1], atol=1e-12)
        np.testing.assert_allclose(data["tip"], want[-1], atol=1e-12)
        coms = [plant.positions(x)[f"com{i}"] for i in range(1, n + 1)]
        np.testing.assert_allclose(data["coms"], coms, atol=1e-12)
    labels = [t.get_text() for t in anim.ax.get_legend().get_texts()]
    assert {"link 1", "link 2", "link 3", "track |x| <= 0.8 m"} <= set(labels)


def test_plots_have_an_axis_per_link():
    from dipcontrol.viz.plots import plot_states, plot_velocities

    _, plant, n = chain("triple")
    lqr = LQR(plant.linearize(), np.ones(2 * n + 2), 1.0)
    traj = simulate(plant, lqr, tilt(n), 2.0)
    for fig, first in ((plot_states(traj), 2), (plot_velocities(traj), 3)):
        axes = fig.axes
        assert len(axes) == n + 1
        for i, ax in enumerate(axes[1:], start=1):
            line = ax.get_lines()[0]
            np.testing.assert_allclose(line.get_ydata(), np.rad2deg(traj.x[:, first + 2 * (i - 1)]))
            assert f"θ{i}" in ax.get_ylabel()


# ---------------------------------------------------------------- files and commands
def run_cli(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_linearize_prints_the_params_it_used(capsys):
    code, out, _ = run_cli(capsys, "linearize", "--preset", "cartpole", "--json")
    d = json.loads(out)
    p = Params.preset("cartpole")
    assert code == 0 and d["params"] == json.loads(json.dumps(p.to_dict()))
    (k,) = p.links
    m, r, J, M, g = k.m, k.l, k.J, p.M, p.g  # r: the hinge-to-COM distance l
    D = (M + m) * (J + m * r**2) - m**2 * r**2  # the rod on a cart (issue 18)
    A, B = np.array(d["A"]), np.array(d["B"])[:, 0]
    assert A.shape == (4, 4)
    assert A[1, 2] == pytest.approx(-(m**2) * r**2 * g / D, rel=1e-12)
    assert A[3, 2] == pytest.approx((M + m) * m * g * r / D, rel=1e-12)
    assert B[1] == pytest.approx((J + m * r**2) / D, rel=1e-12)
    assert B[3] == pytest.approx(-m * r / D, rel=1e-12)
    code, out, _ = run_cli(capsys, "linearize", "--preset", "triple", "--json", "--at", "down-up-up")
    d = json.loads(out)
    assert code == 0 and len(d["params"]["links"]) == 3 and np.shape(d["A"]) == (8, 8)
    assert d["x_eq"] == pytest.approx([0, 0, np.pi, 0, 0, 0, 0, 0])
    code, _, err = run_cli(capsys, "linearize", "--preset", "triple", "--at", "down-up")
    assert code == 2 and "unknown equilibrium 'down-up' for 3 link(s)" in err and err.count("\n") == 1


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_run_balances_and_writes_a_folder_of_n_links(capsys, tmp_path, name):
    p, _, n = chain(name)
    out = tmp_path / name
    code, text, _ = run_cli(capsys, "run", "--preset", name, "--no-animation", "--out", str(out), "--json")
    metrics = json.loads(text)
    assert code == 0 and metrics["status"] in ("stabilized", "not_settled")
    assert list(metrics["signals"]) == ["cart", *(f"theta{i}" for i in range(1, n + 1))]
    assert np.shape(metrics["linear_model"]["A"]) == (2 * n + 2, 2 * n + 2)
    assert all(row["paper"] is None for row in metrics["signals"].values())
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert header == ",".join(
        ["t", "x", "xdot", *(f"theta{i}{d}" for i in range(1, n + 1) for d in ("", "dot")), "u"]
    )
    rows = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert np.abs(rows[-1, 3:-1:2]).max() < np.deg2rad(0.5)  # every link upright at the end
    again = Scenario.from_toml(out / "scenario.toml")
    assert again.params == p and len(again.x0) == 2 * n + 2
    report = (out / "report.html").read_text()
    assert f"{n} link{'s' if n > 1 else ''}, nonlinear plant" in report
    assert f"link {n}" in report and f"link {n + 1}" not in report
    assert {"states.png", "velocities.png", "control.png"} <= {f.name for f in out.iterdir()}


def test_scenario_x0_follows_the_number_of_links(tmp_path):
    s = Scenario(params=Params.preset("triple"))
    assert s.x0 == tuple(paper_x0(3)) and s.x_ref.tolist() == [0.1, 0, 0, 0, 0, 0, 0, 0]
    assert Scenario().x0 == tuple(paper_x0(2))
    with pytest.raises(ConfigError, match=r"^x0 must be 4 finite numbers \[x, xdot, theta1, theta1dot\]"):
        Scenario(params=Params.preset("cartpole"), x0=(0, 0, 0.1, 0, 0, 0))
    with pytest.raises(ConfigError, match="design_params have 2 link"):
        Scenario(params=Params.preset("cartpole"), design_params=Params())
    with pytest.raises(ConfigError, match=r"^rig noise_std has 3 entries but 3 link\(s\) give 4 outputs"):
        Scenario(params=Params.preset("triple"), rig=RigEffects(noise_std=(1e-4, 1e-3, 1e-3)))
    path = tmp_path / "s.toml"
    path.write_text('[params]\npreset = "triple"\nL3 = 0.5\n')
    s = Scenario.from_toml(path)
    assert s.params.n_links == 3 and s.params.L3 == 0.5 and len(s.x0) == 8


def test_commands_whose_stage_takes_the_double_only_refuse_in_one_line(capsys, tmp_path):
    out = tmp_path / "o"
    code, _, err = run_cli(capsys, "analyze", "roa", "--preset", "cartpole", "--out", str(out))
    assert code == 2 and "needs N >= 2 links" in err and err.count("\n") == 1
    assert not out.exists()
    code, _, err = run_cli(capsys, "run", "--preset", "triple", "--x0", "0", "0", "0.1", "0", *NO_MEDIA)
    assert code == 2 and "x0 must be 8 finite numbers" in err
