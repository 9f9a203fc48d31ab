"""The figures of the documentation's capability pages, drawn from the code at build time.

``FIGURES`` maps a file name (``"balance.png"``) to a function that draws that figure with
dipcontrol's public API and saves it as a PNG at the path it is given. The docs build's hook
calls every entry and writes the files into ``docs/generated/``; the pages show them as
``![...](generated/<name>)``. Every run is small (seconds), so the whole set stays well
under a minute. Each figure is saved :data:`WIDTH_PX` pixels wide, its height following the
plot's own aspect ratio.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

DPI = 100
"""Resolution of every figure, dots per inch."""
WIDTH_PX = 800
"""Width of every figure, pixels."""


def _save(fig: Figure, path: Path) -> None:
    """Scale ``fig`` to :data:`WIDTH_PX` wide (aspect kept) and write it as a PNG at ``path``."""
    width, height = fig.get_size_inches()
    fig.set_size_inches(WIDTH_PX / DPI, height * WIDTH_PX / (DPI * width))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=DPI)


def balance(path: Path) -> None:
    """The course report's LQR from the paper's initial state: cart and angles against time."""
    from dipcontrol import LQR, DoublePendulumCart, Params, simulate
    from dipcontrol.control.presets import PAPER_SETPOINT, PAPER_X0
    from dipcontrol.viz import plot_states

    plant = DoublePendulumCart(Params.preset("habib-ayankoso"))
    ctrl = LQR(plant.linearize(), Q=[10, 1, 100, 50, 1000, 1000], R=0.01)
    x_ref = [PAPER_SETPOINT, 0, 0, 0, 0, 0]
    traj = simulate(plant, ctrl, PAPER_X0, 10.0, x_ref=x_ref)
    _save(plot_states(traj), path)


def tune(path: Path) -> None:
    """Best J_optim per generation of a small PSO and GA (paper space, linear plant)."""
    from dipcontrol.tuning import tune as run_tune
    from dipcontrol.viz.plots import plot_convergence

    curves = {}
    for method in ("pso", "ga"):
        result = run_tune(method=method, population=30, generations=15, seed=0, plant="linear")
        curves[f"{method.upper()} 30 x 15"] = result.history[:, 1]
    _save(plot_convergence(curves), path)


def rig_and_lqg(path: Path) -> None:
    """A DLQR with a steady-state Kalman filter (LQG) on a rig with noise, encoders, delay and lag."""
    from dipcontrol import DLQR, DoublePendulumCart, RigEffects, simulate
    from dipcontrol.control.presets import PAPER_X0
    from dipcontrol.estimation import LQG, DiscreteKalmanFilter

    plant = DoublePendulumCart()
    lin = plant.linearize()
    Ts = 0.005
    rig = RigEffects(
        sample_time=Ts,
        noise_std=(1e-4, 1e-3, 1e-3),
        counts_per_rev=4096,
        delay=0.002,
        actuator_tau=0.01,
        seed=0,
    )
    lqg = LQG(
        DLQR(lin, [1e4, 1, 1, 1, 1, 1], 1.0, Ts),
        DiscreteKalmanFilter(lin, W=[1e-4] * 6, V=[1e-8, 1e-6, 1e-6], dt=Ts),
    )
    traj = simulate(plant, lqg, PAPER_X0, 6.0, x_ref=[0.1, 0, 0, 0, 0, 0], u_max=30, effects=rig)

    from dipcontrol.viz.plots import new_figure

    fig = new_figure(8.0, 6.0)
    axes = fig.subplots(3, 1, sharex=True)
    rows = ((0, "cart x (m)", 1.0), (2, "theta1 (deg)", 180 / np.pi), (4, "theta2 (deg)", 180 / np.pi))
    for ax, (i, label, scale) in zip(axes, rows, strict=True):
        ax.plot(traj.t, traj.x[:, i] * scale, color="tab:blue", lw=1.2, label="true state")
        ax.plot(traj.t, traj.x_est[:, i] * scale, "--", color="tab:orange", lw=1.0, label="Kalman estimate")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"LQG on a noisy, quantised, delayed rig at {1 / Ts:.0f} Hz ({traj.status})")
    _save(fig, path)


def swing_up(path: Path) -> None:
    """A 2.0 s swing-up plan from down-down and the TVLQR closed loop that tracks it."""
    from dipcontrol.planning import plan_swingup
    from dipcontrol.viz.plots import plot_plan_tracking

    plan = plan_swingup(u_max=20, x_max=0.5, T=2.0, N=40, starts=2)
    traj = plan.simulate()
    fig = plot_plan_tracking(plan.t, plan.x, plan.u, traj, u_max=plan.u_max, x_max=plan.x_max)
    fig.suptitle(f"Swing-up, T = {plan.T:.1f} s, windings {plan.windings}: {traj.status}")
    _save(fig, path)


def nmpc(path: Path) -> None:
    """NMPC (horizon 25 x 20 ms) balancing from a 10 deg equal tilt under 20 N and 0.5 m."""
    from dipcontrol import DoublePendulumCart, simulate
    from dipcontrol.control.nmpc import NMPC
    from dipcontrol.viz.plots import new_figure

    ctrl = NMPC(horizon=25, sample_time=0.02, u_max=20, x_max=0.5)
    tilt = np.deg2rad(10.0)
    traj = simulate(DoublePendulumCart(), ctrl, [0, 0, tilt, 0, tilt, 0], 4.0, u_max=20, x_max=0.5)
    stats = ctrl.statistics()

    fig = new_figure(8.0, 6.5)
    ax_x, ax_a, ax_u, ax_s = fig.subplots(4, 1, sharex=True)
    ax_x.plot(traj.t, traj.x[:, 0], color="tab:blue")
    ax_x.set_ylabel("cart x (m)")
    ax_a.plot(traj.t, np.rad2deg(traj.x[:, 2]), label="theta1")
    ax_a.plot(traj.t, np.rad2deg(traj.x[:, 4]), label="theta2")
    ax_a.set_ylabel("angle (deg)")
    ax_a.legend(loc="best", fontsize="small")
    ax_u.plot(traj.t, traj.u, color="tab:green")
    for sign in (-1, 1):
        ax_u.axhline(sign * 20, color="tab:red", ls=":", lw=1)
    ax_u.set_ylabel("force u (N)")
    ax_s.plot(ctrl.stats.t, np.array(ctrl.stats.seconds) * 1e3, ".", ms=3, color="0.3")
    ax_s.axhline(stats.sample_time_ms, color="tab:red", ls=":", lw=1, label="sample period")
    ax_s.set_ylabel("solve (ms)")
    ax_s.set_xlabel("time (s)")
    ax_s.legend(loc="best", fontsize="small")
    for ax in (ax_x, ax_a, ax_u, ax_s):
        ax.grid(True, alpha=0.3)
    fig.suptitle(
        f"NMPC from a 10 deg tilt ({traj.status}); solve time median {stats.median_ms:.1f} ms, "
        f"p95 {stats.p95_ms:.1f} ms on the machine that built these docs",
        fontsize="small",
    )
    _save(fig, path)


def mujoco_gym(path: Path) -> None:
    """The same DLQR closed loop in MuJoCo and in dipcontrol's own simulator."""
    from dipcontrol import DLQR, DoublePendulumCart, Params, simulate
    from dipcontrol.control.presets import PAPER_X0
    from dipcontrol.viz.plots import new_figure

    params = Params.preset("habib-ayankoso")
    plant = DoublePendulumCart(params)
    ctrl = DLQR(plant.linearize(), [10, 1, 100, 50, 1000, 1000], 0.01, 0.01)
    ours = simulate(plant, ctrl, PAPER_X0, 3.0)
    fig = new_figure(8.0, 4.5)
    ax_a, ax_d = fig.subplots(2, 1, sharex=True)
    ax_a.plot(ours.t, np.rad2deg(ours.x[:, 2]), color="tab:blue", label="theta1, dipcontrol (DOP853)")
    ax_a.plot(ours.t, np.rad2deg(ours.x[:, 4]), color="tab:orange", label="theta2, dipcontrol (DOP853)")
    try:
        from dipcontrol.interop.mujoco import simulate as simulate_mujoco

        theirs = simulate_mujoco(params, ctrl, PAPER_X0, 3.0)
    except ImportError:  # the mujoco extra is not installed: draw ours alone and say so
        fig.suptitle("MuJoCo is not installed here: dipcontrol's run alone", fontsize="small")
        ax_d.set_visible(False)
    else:
        ax_a.plot(theirs.t, np.rad2deg(theirs.x[:, 2]), "k:", lw=1.5, label="theta1, MuJoCo (RK4)")
        ax_a.plot(theirs.t, np.rad2deg(theirs.x[:, 4]), "k--", lw=1.0, label="theta2, MuJoCo (RK4)")
        gap = np.abs(np.interp(ours.t, theirs.t, theirs.x[:, 2]) - ours.x[:, 2])
        ax_d.semilogy(ours.t, np.maximum(gap, 1e-16), color="0.3")
        ax_d.set_ylabel("|theta1 gap| (rad)")
        fig.suptitle("A 100 Hz DLQR in MuJoCo and in dipcontrol", fontsize="small")
    ax_a.set_ylabel("angle (deg)")
    ax_a.legend(loc="best", fontsize="x-small")
    ax_d.set_xlabel("time (s)")
    for ax in (ax_a, ax_d):
        ax.grid(True, alpha=0.3)
    _save(fig, path)


def pareto(path: Path) -> None:
    """A small NSGA-II front of settling time against peak force (paper space, nonlinear plant)."""
    from dipcontrol.tuning.pareto import FRONT_OBJECTIVES, pareto_front
    from dipcontrol.viz.plots import plot_pareto

    names = ("settling", "peak_force")
    front = pareto_front(names, population=24, generations=8, seed=0)
    columns = [FRONT_OBJECTIVES[n].column for n in names]
    designs = {name: [d["values"].get(c, np.nan) for c in columns] for name, d in front.designs.items()}
    labels = [FRONT_OBJECTIVES[n].label for n in names]
    fig = plot_pareto(front.values, labels, designs, title="NSGA-II, population 24, 8 generations")
    _save(fig, path)


FIGURES: dict[str, Callable[[Path], None]] = {
    "balance.png": balance,
    "tune.png": tune,
    "rig-and-lqg.png": rig_and_lqg,
    "swing-up.png": swing_up,
    "nmpc.png": nmpc,
    "mujoco-gym.png": mujoco_gym,
    "pareto.png": pareto,
}
"""File name -> the function that draws that figure and saves it at the path it is given."""


def write_all(folder: Path) -> list[Path]:
    """Draw every figure of :data:`FIGURES` into ``folder``; returns the written paths."""
    paths = []
    for name, draw in FIGURES.items():
        draw(folder / name)
        paths.append(folder / name)
    return paths


if __name__ == "__main__":
    import sys
    import time

    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent / "generated"
    for name, draw in FIGURES.items():
        start = time.perf_counter()
        draw(out / name)
        print(f"{name}: {time.perf_counter() - start:.1f} s")
