"""Tests of dipcontrol.viz.plots: figure content (axes, units, legends, data) and the written files.

Expected values come from the trajectory itself, from dipcontrol.analysis.metrics.step_info (a separate,
independently tested module), from the definition of the settling band, from energy conservation
of the passive frictionless plant and from the closed form of the potential energy.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

from dipcontrol.analysis.evaluation import evaluate
from dipcontrol.analysis.metrics import step_info
from dipcontrol.control.state_feedback import LQR
from dipcontrol.control.time_varying import OpenLoop
from dipcontrol.sim import simulate
from dipcontrol.viz import plots as viz

X0 = [0.0, 0.0, 0.0873, 0.0, 0.0873, 0.0]
Q_PAPER = [10, 1, 100, 50, 1000, 1000]


@pytest.fixture(scope="module")
def lqr_run(paper_plant, paper_linear):
    ctrl = LQR(paper_linear, Q_PAPER, 0.01)
    return simulate(paper_plant, ctrl, X0, 10.0, x_ref=[0.1, 0, 0, 0, 0, 0], u_max=60.0)


@pytest.fixture(scope="module")
def passive_run(paper_plant):
    return simulate(paper_plant, OpenLoop(), X0, 2.0)


def _by_gid(ax, gid):
    return [a for a in ax.get_children() if a.get_gid() == gid]


def _legend_texts(ax):
    legend = ax.get_legend()
    assert legend is not None, f"axis {ax.get_ylabel()!r} has no legend"
    return [t.get_text() for t in legend.get_texts()]


def test_plot_states_axes_units_and_data(lqr_run):
    fig = viz.plot_states(lqr_run)
    assert isinstance(fig, Figure)
    axes = fig.axes
    assert len(axes) == 3
    assert [ax.get_ylabel().rsplit("(", 1)[1] for ax in axes] == ["m)", "deg)", "deg)"]
    assert axes[-1].get_xlabel() == "time t (s)"
    for ax, col, scale in zip(axes, (0, 2, 4), (1.0, 180 / np.pi, 180 / np.pi), strict=True):
        line = ax.get_lines()[0]
        np.testing.assert_allclose(line.get_xdata(), lqr_run.t)
        np.testing.assert_allclose(line.get_ydata(), lqr_run.x[:, col] * scale)
        texts = _legend_texts(ax)
        assert "set-point" in texts and any(t.startswith("stepinfo band") for t in texts)
        assert any(t.startswith("settling time") for t in texts)


def test_settling_marker_is_the_metrics_stepinfo_and_enters_the_band(lqr_run):
    """The plot shows the metrics table's settling time: stepinfo, 2 % of the peak error about
    y(end); the band is checked from its definition, the time against metrics.json's number."""
    fig = viz.plot_states(lqr_run)
    table = evaluate(lqr_run)["signals"]
    targets = {0: 0.1, 2: 0.0, 4: 0.0}  # the set-point of each signal
    for ax, (col, target), name in zip(fig.axes, targets.items(), ("cart", "theta1", "theta2"), strict=True):
        y = lqr_run.x[:, col]
        scale = 1.0 if col == 0 else 180 / np.pi
        (marker,) = _by_gid(ax, "settling-time")
        ts = marker.get_xdata()[0]
        assert ts == table[name]["settling_time"]
        expected = step_info(lqr_run.t, y)  # yfinal = y(end), classic: as the paper's table
        assert ts == pytest.approx(expected.settling_time, abs=1e-12)
        half = 0.02 * np.max(np.abs(y - y[-1]))
        (band,) = _by_gid(ax, "settling-band")
        lo, hi = band.get_y(), band.get_y() + band.get_height()
        assert (lo, hi) == pytest.approx(((y[-1] - half) * scale, (y[-1] + half) * scale))
        after = lqr_run.t > ts + 1e-9
        assert np.all(np.abs(y[after] - y[-1]) <= half)
        before = np.flatnonzero(lqr_run.t < ts)[-1]
        assert abs(y[before] - y[-1]) > half
        (setpoint,) = _by_gid(ax, "setpoint")
        assert setpoint.get_ydata()[0] == pytest.approx(target * scale)
        assert "stepinfo" in " ".join(_legend_texts(ax))


def test_unsettled_run_has_no_settling_marker(passive_run):
    fig = viz.plot_states(passive_run)
    for ax in fig.axes:
        assert _by_gid(ax, "settling-time") == []
        assert "not settled in the record" in _legend_texts(ax)


def test_the_viz_package_plots_the_states_and_animates_on_the_recorded_plant(lqr_run):
    import dipcontrol.viz

    fig = dipcontrol.viz.plot_states(lqr_run)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 3 and fig.axes[0].get_ylabel() == "cart position x (m)"
    anim = dipcontrol.viz.animate(lqr_run, fps=5)
    assert anim.n_frames == 51  # 10 s at 5 frames per second, both ends


def test_velocities(lqr_run):
    fig = viz.plot_velocities(lqr_run)
    units = [ax.get_ylabel().rsplit("(", 1)[1] for ax in fig.axes]
    assert units == ["m/s)", "deg/s)", "deg/s)"]
    for ax, col, scale in zip(fig.axes, (1, 3, 5), (1.0, 180 / np.pi, 180 / np.pi), strict=True):
        np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), lqr_run.x[:, col] * scale)
        assert _legend_texts(ax)


def test_control_with_and_without_limits(lqr_run, passive_run):
    fig = viz.plot_control(lqr_run)
    (ax,) = fig.axes
    assert ax.get_ylabel() == "force u (N)" and ax.get_xlabel() == "time t (s)"
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), lqr_run.u)
    limits = sorted(line.get_ydata()[0] for line in _by_gid(ax, "force-limit"))
    assert limits == [-60.0, 60.0]
    assert "limit ±60 N" in _legend_texts(ax)
    assert np.abs(lqr_run.u).max() == pytest.approx(60.0)  # the limit was active
    (ax,) = viz.plot_control(passive_run).axes
    assert _by_gid(ax, "force-limit") == []


def test_energy_is_conserved_and_matches_the_closed_form(passive_run, paper_plant):
    (ax,) = viz.plot_energy(passive_run, paper_plant).axes
    assert ax.get_ylabel() == "energy (J)"
    lines = {line.get_label(): line.get_ydata() for line in ax.get_lines()}
    assert set(lines) == {"kinetic", "potential", "total"}
    assert _legend_texts(ax) == ["kinetic", "potential", "total"]
    np.testing.assert_allclose(lines["total"], lines["kinetic"] + lines["potential"])
    # No force, no friction: energy is conserved (to the integrator's tolerance).
    assert np.ptp(lines["total"]) < 1e-6 * abs(lines["total"][0])
    assert lines["kinetic"][0] == 0.0  # starts at rest
    p = paper_plant.params
    th1, th2 = X0[2], X0[4]
    v0 = p.g * ((p.m1 * p.l1 + p.m2 * p.L1) * np.cos(th1) + p.m2 * p.l2 * np.cos(th2))
    assert lines["potential"][0] == pytest.approx(v0, rel=1e-12)


def test_overlay(lqr_run, passive_run):
    fig = viz.overlay({"lqr": lqr_run, "none": passive_run}, "theta1")
    (ax,) = fig.axes
    assert ax.get_ylabel() == "link 1 angle θ1 (deg)"
    assert _legend_texts(ax) == ["lqr", "none"]
    for line, run in zip(ax.get_lines(), (lqr_run, passive_run), strict=True):
        np.testing.assert_allclose(line.get_xdata(), run.t)
        np.testing.assert_allclose(line.get_ydata(), np.rad2deg(run.x[:, 2]))
    (ax,) = viz.overlay({"lqr": lqr_run}, "u").axes
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), lqr_run.u)
    with pytest.raises(ValueError, match="unknown signal 'xdot'"):
        viz.overlay({"lqr": lqr_run}, "xdot")
    with pytest.raises(ValueError, match="at least one"):
        viz.overlay({}, "cart")


def test_convergence():
    ga, pso = np.geomspace(100.0, 0.5, 25), np.geomspace(80.0, 0.1, 25)
    (ax,) = viz.plot_convergence({"GA": ga, "PSO": pso}).axes
    assert _legend_texts(ax) == ["GA", "PSO"]
    assert ax.get_xlabel() == "generation" and ax.get_yscale() == "log"
    np.testing.assert_array_equal(ax.get_lines()[0].get_xdata(), np.arange(1, 26))
    np.testing.assert_allclose(ax.get_lines()[1].get_ydata(), pso)
    (ax,) = viz.plot_convergence(np.array([[3.0, 2.0, 1.5], [4.0, 2.5, 2.0]])).axes
    assert _legend_texts(ax) == ["run 1", "run 2"] and ax.get_yscale() == "linear"
    with pytest.raises(ValueError, match="1-D"):
        viz.plot_convergence({"GA": np.ones((2, 2))})


def test_save_figure_png_and_svg(tmp_path, lqr_run):
    fig = viz.plot_control(lqr_run)
    paths = viz.save_figure(fig, tmp_path / "sub" / "control", formats=("png", "svg"), dpi=50)
    assert [p.name for p in paths] == ["control.png", "control.svg"]
    with Image.open(paths[0]) as im:
        assert im.format == "PNG"
        assert im.size == tuple(round(v * 50) for v in fig.get_size_inches())
    svg = paths[1].read_text(encoding="utf-8")
    assert "<svg" in svg and "<text" not in svg  # text drawn as paths: no font needed
    assert 'xlink:href="http' not in svg and "<dc:date>" not in svg
    with pytest.raises(ValueError, match="unknown figure format"):
        viz.save_figure(fig, tmp_path / "x", formats=("jpg",))


@pytest.mark.slow
def test_write_plots_energy_only_for_passive_runs(tmp_path, lqr_run, passive_run):
    active = viz.write_plots(lqr_run, tmp_path / "a")
    assert sorted(p.name for p in active) == ["control.png", "states.png", "velocities.png"]
    passive = viz.write_plots(passive_run, tmp_path / "p", formats=("png", "svg"), dpi=40)
    assert sorted(p.name for p in passive) == sorted(
        f"{n}.{f}" for n in ("states", "velocities", "control", "energy") for f in ("png", "svg")
    )
    assert all(p.is_file() and p.stat().st_size > 0 for p in passive)
    assert viz.is_passive(passive_run) and not viz.is_passive(lqr_run)
