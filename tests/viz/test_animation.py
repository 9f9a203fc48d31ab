"""Tests of dipcontrol.viz.animation: frame count and times, drawn geometry, GIF / MP4 / HTML output.

The drawn points are compared with ``DoublePendulumCart.positions`` of the state interpolated
here from the trajectory at the documented frame times; the GIF is read back with Pillow.
"""

from __future__ import annotations

import re
import sys

import numpy as np
import pytest
from PIL import Image, ImageSequence

from dipcontrol.control.state_feedback import LQR
from dipcontrol.control.time_varying import OpenLoop
from dipcontrol.sim import simulate
from dipcontrol.viz.animation import Animator

X0 = [0.0, 0.0, 0.0873, 0.0, 0.0873, 0.0]


@pytest.fixture(scope="module")
def lqr_run(paper_plant, paper_linear):
    ctrl = LQR(paper_linear, [10, 1, 100, 50, 1000, 1000], 0.01)
    return simulate(paper_plant, ctrl, X0, 2.0, x_ref=[0.1, 0, 0, 0, 0, 0])


@pytest.fixture(scope="module")
def fall_run(paper_plant):
    run = simulate(paper_plant, OpenLoop(), X0, 3.0)
    assert run.status == "fell"
    return run


def _state_at(run, t):
    return np.array([np.interp(t, run.t, run.x[:, i]) for i in range(6)])


@pytest.mark.parametrize(("fps", "speed", "expected"), [(15, 1.0, 31), (10, 2.0, 11), (30, 0.5, 121)])
def test_frame_count_and_times(lqr_run, paper_plant, fps, speed, expected):
    anim = Animator(lqr_run, paper_plant, fps=fps, speed=speed)
    # 2 s of simulation, one frame every speed / fps simulated seconds, plus the frame at t = 0.
    assert anim.n_frames == expected == round(2.0 * fps / speed) + 1
    np.testing.assert_allclose(anim.frame_times(), np.arange(expected) * speed / fps, atol=1e-12)


def test_last_frame_time_clipped_to_a_fall(fall_run, paper_plant):
    anim = Animator(fall_run, paper_plant, fps=30)
    t_end = fall_run.t[-1]
    assert anim.n_frames == round(t_end * 30) + 1
    times = anim.frame_times()
    assert times[-1] == pytest.approx(t_end) and np.all(np.diff(times) > 0)


@pytest.mark.parametrize("k", [0, 7, 18, 30])
def test_drawn_points_are_the_model_positions(lqr_run, paper_plant, k):
    anim = Animator(lqr_run, paper_plant, fps=15)
    drawn = anim.frame_data(k)
    pts = paper_plant.positions(_state_at(lqr_run, k / 15))
    np.testing.assert_allclose(drawn["tip"], pts["tip"], atol=1e-12)
    np.testing.assert_allclose(drawn["link1"], [pts["cart"], pts["hinge2"]], atol=1e-12)
    np.testing.assert_allclose(drawn["link2"], [pts["hinge2"], pts["tip"]], atol=1e-12)
    np.testing.assert_allclose(drawn["coms"], [pts["com1"], pts["com2"]], atol=1e-12)
    np.testing.assert_allclose(drawn["hinges"], [pts["cart"], pts["hinge2"]], atol=1e-12)
    # The cart box is centred on the hinge of link 1.
    centre = drawn["cart"] + drawn["cart_size"] / 2
    np.testing.assert_allclose(centre, pts["cart"], atol=1e-12)
    assert drawn["time"].startswith(f"t = {k / 15:.2f} s")


def test_trail_follows_the_tip_for_its_length(lqr_run, paper_plant):
    anim = Animator(lqr_run, paper_plant, fps=15, trail=0.4)  # 6 frames of trail
    assert anim.frame_data(0)["trail"].shape == (0, 2, 2)
    for k, n_seg in ((3, 3), (20, 6)):
        trail = anim.frame_data(k)["trail"]
        assert trail.shape == (n_seg, 2, 2)
        older = paper_plant.positions(_state_at(lqr_run, (k - n_seg) / 15))["tip"]
        np.testing.assert_allclose(trail[0, 0], older, atol=1e-12)
        np.testing.assert_allclose(trail[-1, 1], anim.frame_data(k)["tip"], atol=1e-12)
    alphas = anim.frame_data(20)["trail_alpha"]
    assert alphas.shape == (6,) and alphas[-1] == 1.0
    assert np.all(np.diff(alphas) > 0)  # fading: the oldest segment is the faintest


def test_force_arrow_points_along_u(lqr_run, fall_run, paper_plant):
    anim = Animator(lqr_run, paper_plant, fps=15)
    for k in (0, 5, 20):
        u = np.interp(k / 15, lqr_run.t, lqr_run.u)
        drawn = anim.frame_data(k)
        head = drawn["arrow"][0]  # FancyArrow's outline starts at the head's point
        cart_x = paper_plant.positions(_state_at(lqr_run, k / 15))["cart"][0]
        assert np.sign(head[0] - cart_x) == np.sign(u) != 0
    u_peak = np.abs(lqr_run.u).max()
    lengths = [abs(anim.frame_data(k)["arrow"][0, 0] - anim.frame_data(k)["link1"][0, 0]) for k in (0, 10)]
    u_k = [abs(np.interp(k / 15, lqr_run.t, lqr_run.u)) for k in (0, 10)]
    assert lengths[0] / lengths[1] == pytest.approx(u_k[0] / u_k[1], rel=1e-9)
    assert u_k[0] == pytest.approx(u_peak)  # the largest force draws the longest arrow
    passive = Animator(fall_run, paper_plant, fps=30)
    assert passive.frame_data(3)["arrow"].shape == (0, 2)  # u = 0: no arrow


def test_status_text_only_on_the_last_frame(fall_run, paper_plant):
    anim = Animator(fall_run, paper_plant, fps=30)
    assert anim.frame_data(anim.n_frames - 2)["status"] == ""
    assert anim.frame_data(anim.n_frames - 1)["status"] == f"fell at {fall_run.t_event:.2f} s"
    assert 0.5 < fall_run.t_event < 0.7


def test_view_contains_every_frame(lqr_run, paper_plant):
    anim = Animator(lqr_run, paper_plant, fps=15)
    (x_lo, x_hi), (y_lo, y_hi) = anim.ax.get_xlim(), anim.ax.get_ylim()
    states = np.array([_state_at(lqr_run, t) for t in anim.frame_times()])
    for xy in paper_plant.positions(states).values():
        assert np.all((x_lo < xy[:, 0]) & (xy[:, 0] < x_hi))
        assert np.all((y_lo < xy[:, 1]) & (xy[:, 1] < y_hi))
    assert x_lo < 0.1 < x_hi  # the set-point


@pytest.mark.parametrize("dpi", [40, 80])
def test_gif_frames_and_pixel_size(tmp_path, lqr_run, paper_plant, dpi):
    anim = Animator(lqr_run, paper_plant, fps=15, dpi=dpi)
    path = anim.save_gif(tmp_path / "run.gif")
    with Image.open(path) as gif:
        assert gif.format == "GIF"
        frames = [np.array(f.convert("RGB")) for f in ImageSequence.Iterator(gif)]
        assert gif.info["duration"] == pytest.approx(1000 / 15, abs=10)  # GIF: 10 ms steps
    assert len(frames) == round(2.0 * 15) + 1
    width, height = anim.figure.get_size_inches()
    assert frames[0].shape[:2] == (round(height * dpi), round(width * dpi))
    assert np.any(frames[0] != frames[-1])


def test_invalid_arguments(lqr_run, paper_plant):
    with pytest.raises(ValueError, match="fps must be > 0"):
        Animator(lqr_run, paper_plant, fps=0)
    with pytest.raises(ValueError, match="trail must be >= 0 s"):
        Animator(lqr_run, paper_plant, trail=-1)
    anim = Animator(lqr_run, paper_plant, fps=5)
    with pytest.raises(ValueError, match=r"frame index must be an integer in \[0, 11\)"):
        anim.frame_data(11)


def test_jshtml_embeds_every_frame(fall_run, paper_plant):
    anim = Animator(fall_run, paper_plant, fps=10, dpi=30)
    page = anim.to_jshtml()
    assert len(re.findall(r"frames\[\d+\] = \"data:image/png;base64,", page)) == anim.n_frames


def test_mp4_without_the_extra_names_it(monkeypatch, lqr_run, paper_plant, tmp_path):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails as if absent
    anim = Animator(lqr_run, paper_plant, fps=5)
    with pytest.raises(ValueError, match=r"pip install 'dipcontrol\[mp4\]'"):
        anim.save_mp4(tmp_path / "run.mp4")


def test_mp4_frames_and_size(tmp_path, fall_run, paper_plant):
    ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="the mp4 extra (imageio-ffmpeg) is not installed")
    anim = Animator(fall_run, paper_plant, fps=30, dpi=50)
    path = anim.save_mp4(tmp_path / "run.mp4")
    reader = ffmpeg.read_frames(str(path))
    meta = next(reader)
    reader.close()  # while ffmpeg runs: read to the end, imageio-ffmpeg leaves its stdin pipe open
    assert ffmpeg.count_frames_and_secs(str(path))[0] == anim.n_frames
    width, height = anim.figure.get_size_inches() * 50
    assert tuple(meta["size"]) == (round(width) // 2 * 2, round(height) // 2 * 2)


def test_track_limits_are_drawn_when_the_run_had_one(paper_plant, paper_linear):
    """A run on a finite track shows its end stops at +-x_max (and the view includes them)."""
    ctrl = LQR(paper_linear, np.eye(6), 1.0)
    run = simulate(paper_plant, ctrl, X0, 0.5, x_max=0.7)
    anim = Animator(run, paper_plant)
    stops = [line for line in anim.ax.lines if line.get_label().startswith("track |x| <=")]
    assert len(stops) == 1 and stops[0].get_label() == "track |x| <= 0.7 m"
    xs = sorted(
        {
            float(x)
            for line in anim.ax.lines
            for x in line.get_xdata()
            if line.get_color() == "tab:red" and len(line.get_xdata()) == 2
        }
    )
    assert xs == [-0.7, 0.7]
    lo, hi = anim.ax.get_xlim()
    assert lo < -0.7 and hi > 0.7
    free = Animator(simulate(paper_plant, ctrl, X0, 0.5), paper_plant)
    assert not [line for line in free.ax.lines if line.get_label().startswith("track")]
