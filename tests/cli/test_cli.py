"""Command-line interface: outputs, written files, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys

import numpy as np
import pytest
from _helpers import ROOT

from dipcontrol import DoublePendulumCart
from dipcontrol.cli import main
from dipcontrol.io.controller_spec import build_controller
from dipcontrol.io.scenario import Scenario
from dipcontrol.model.params import Params

NO_MEDIA = ["--no-plots", "--no-animation", "--no-report"]


def run_cli(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_linearize_json(capsys):
    code, out, _ = run_cli(capsys, "linearize", "--json")
    d = json.loads(out)
    assert code == 0 and set(d) >= {"A", "B", "C", "D", "poles", "controllable", "params"}
    assert round(d["A"][3][2], 4) == 53.0796 and d["controllable"] is True
    assert len(d["poles"]) == 6 and all(len(p) == 2 for p in d["poles"])
    assert d["params"] == Params().to_dict()


@pytest.mark.slow
def test_linearize_other_equilibrium_and_symbolic(capsys):
    code, out, _ = run_cli(capsys, "linearize", "--at", "down-down", "--preset", "uniform-rods")
    assert code == 0 and "down-down" in out and "controllable: True" in out
    code, out, _ = run_cli(capsys, "linearize", "--symbolic", "--json")
    d = json.loads(out)
    assert "\\cos" in d["latex"]["mass_matrix"] and "J_{1}" in d["latex"]["B"]


def test_linearize_params_file(capsys, tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("M = 2.0\n")
    code, out, _ = run_cli(capsys, "linearize", "--params", str(f), "--json")
    assert code == 0 and json.loads(out)["params"]["M"] == 2.0


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["linearize", "--preset", "nope"], "known presets: cartpole, habib-ayankoso, triple, uniform-rods"),
        (["analyze", "roa", "--preset", "cartpole"], "needs N >= 2 links"),
        (["run", "--preset", "triple", "--controller", "paper-ga", *NO_MEDIA], "is a design of the double"),
        (["linearize", "--at", "sideways"], "unknown equilibrium 'sideways' for 2 link(s)"),
        (["linearize", "--bogus"], "unrecognized arguments"),
        (["nosuch"], "invalid choice"),
        (["run", "--controller", "nope", *NO_MEDIA], "unknown controller 'nope'"),
        (["run", "--x0", "0", "0", "nan", "0", "0", "0", *NO_MEDIA], "x0"),
        (["run", "--t-final", "-1", *NO_MEDIA], "t_final must be > 0"),
        (["run", "--format", "jpg"], "--format"),
        (["compare", "--t-final", "0"], "t-final"),
        (["compare", "--format", "png,gif"], "--format"),
        (["analyze", "robustness", "--samples", "1e10"], "argument --samples: invalid int value"),
        (["tune", "--population", "1e8"], "argument --population: invalid int value"),
        (["analyze", "roa", "--controller", "nope"], "unknown controller 'nope'"),
    ],
)
def test_bad_input_one_line_exit_2(capsys, args, match):
    code, _out, err = run_cli(capsys, *args)
    assert code == 2
    assert err.startswith("error: ") and err.count("\n") == 1 and match in err
    assert "Traceback" not in err


def test_bad_files_exit_2(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\nfoo = 1\n")
    code, _, err = run_cli(capsys, "run", "--config", str(bad), *NO_MEDIA, "--out", str(tmp_path / "o"))
    assert code == 2 and "unknown scenario key(s) foo" in err
    assert not (tmp_path / "o").exists()
    ctl = tmp_path / "c.toml"
    ctl.write_text("[controller]\ntype = 'lqr'\nQ = [1, 1, 1, 1, 1, -1]\nR = 1\n")
    code, _, err = run_cli(
        capsys, "run", "--controller-file", str(ctl), *NO_MEDIA, "--out", str(tmp_path / "o")
    )
    assert code == 2 and "Q is not positive semidefinite" in err
    assert not (tmp_path / "o").exists()
    code, _, err = run_cli(capsys, "run", *NO_MEDIA, "--out", "/proc/no/such/dir")
    assert code == 2 and err.startswith("error: ")


@pytest.mark.slow
def test_run_writes_reproducible_results(capsys, tmp_path):
    out = tmp_path / "run1"
    code, text, _ = run_cli(capsys, "run", *NO_MEDIA, "--out", str(out))
    assert code == 0 and "status: stabilized" in text and "Table II" in text
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "scenario.toml", "trajectory.csv"]
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "stabilized" and set(m["signals"]) == {"cart", "theta1", "theta2"}
    assert m["controller"]["name"] == "report"
    # the resolved scenario reproduces the run
    again = tmp_path / "run2"
    code, _, _ = run_cli(
        capsys, "run", "--config", str(out / "scenario.toml"), *NO_MEDIA, "--out", str(again)
    )
    m2 = json.loads((again / "metrics.json").read_text())
    assert m2["signals"] == m["signals"] and m2["controller"]["K"] == m["controller"]["K"]
    # refuses a non-empty folder, then --force
    code, _, err = run_cli(capsys, "run", *NO_MEDIA, "--out", str(out))
    assert code == 2 and "--force" in err
    (out / "notes.txt").write_text("an old file")
    assert run_cli(capsys, "run", *NO_MEDIA, "--out", str(out), "--force")[0] == 0
    # a forced write replaces the folder whole: the old file is gone, nothing staged is left
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "scenario.toml", "trajectory.csv"]
    assert not list(tmp_path.glob(".dipcontrol-*"))


def test_run_json_and_flags(capsys, tmp_path):
    code, out, _ = run_cli(
        capsys,
        "run",
        *NO_MEDIA,
        "--json",
        "--out",
        str(tmp_path / "r"),
        "--controller",
        "paper-poles",
        "--plant",
        "linear",
        "--t-final",
        "5",
        "--u-max",
        "100",
    )
    d = json.loads(out)
    assert code == 0 and d["plant"] == "linear" and d["controller"]["type"] == "poles"
    assert d["max_abs_u"] <= 100 + 1e-9
    assert d["signals"]["cart"]["paper"]["peak"] == 0.2249


def test_examples_load_and_design():

    files = sorted(ROOT.joinpath("examples").glob("*.toml"))
    assert len(files) >= 3
    for f in files:
        s = Scenario.from_toml(f)
        lin = DoublePendulumCart(s.params).linearize()
        ctrl = build_controller(s.controller, lin)
        poles = ctrl.poles  # closed loop: s-plane, or z-plane for a sampled design
        assert (np.abs(poles).max() < 1) if ctrl.sample_time else (poles.real.max() < 0), f.name


@pytest.mark.slow
def test_compare_json_rows_and_paper_peaks(capsys):
    code, out, _ = run_cli(capsys, "compare", "--json")
    rows = json.loads(out)
    assert code == 0 and len(rows) == 7 * 3 * 2
    assert set(rows[0]) >= {
        "controller",
        "signal",
        "plant",
        "status",
        "rise_time",
        "settling_time",
        "peak",
        "steady_state_error",
        "paper",
    }
    lin = {(r["controller"], r["signal"]): r for r in rows if r["plant"] == "linear"}
    for name in ("paper-poles", "paper-q1", "paper-q2", "paper-q4", "paper-pso"):
        for sig in ("cart", "theta1", "theta2"):
            r = lin[(name, sig)]
            assert r["peak"] == pytest.approx(r["paper"]["peak"], rel=0.015), (name, sig)
    nl = {(r["controller"], r["signal"]): r for r in rows if r["plant"] == "nonlinear"}
    assert nl[("paper-pso", "cart")]["status"] == "fell"
    assert nl[("paper-poles", "cart")]["status"] == "stabilized"


def test_q1_settling_times_on_the_paper_horizon():
    """The paper's Q1 settling times are stepinfo on a 5 s record (yfinal = y(5 s))."""
    from dipcontrol.analysis.metrics import step_info
    from dipcontrol.analysis.paper import PAPER_RESULTS, paper_trajectories

    traj = paper_trajectories(5.0, "linear")["paper-q1"]
    for i, sig in enumerate(("cart", "theta1", "theta2")):
        ts = step_info(traj.t, traj.y[:, i]).settling_time
        assert ts == pytest.approx(PAPER_RESULTS["paper-q1"][sig]["settling_time"], rel=0.01)


@pytest.mark.slow
def test_version_and_help():
    out = subprocess.run(
        [sys.executable, "-m", "dipcontrol", "--version"], capture_output=True, text=True, check=True
    ).stdout
    assert out.startswith("dipcontrol ")
    out = subprocess.run(
        [sys.executable, "-m", "dipcontrol", "--help"], capture_output=True, text=True, check=True
    ).stdout
    assert "linearize" in out and "run" in out and "compare" in out


@pytest.mark.slow
def test_full_run_writes_media_and_report_rebuilds(capsys, tmp_path):
    out = tmp_path / "full"
    code, _, _ = run_cli(
        capsys, "run", "--out", str(out), "--t-final", "2", "--fps", "10", "--format", "png,svg"
    )
    names = {p.name for p in out.iterdir()}
    assert (
        code == 0
        and {"states.png", "states.svg", "control.png", "velocities.png", "animation.gif", "report.html"}
        <= names
    )
    first = (out / "report.html").read_text()
    (out / "report.html").unlink()
    code, _text, _ = run_cli(capsys, "report", str(out))
    assert code == 0 and (out / "report.html").read_text() == first
    code, _, err = run_cli(capsys, "report", str(tmp_path / "missing"))
    assert code == 2 and err.startswith("error: ")


@pytest.mark.slow
def test_compare_plot(capsys, tmp_path):
    code, _, err = run_cli(capsys, "compare", "--plot", "--out", str(tmp_path / "c"), "--t-final", "3")
    files = sorted(p.name for p in (tmp_path / "c").iterdir())
    assert code == 0 and len(files) == 8 and "linear-cart.png" in files and "wrote 8 figures" in err


def test_run_mp4(capsys, tmp_path):
    pytest.importorskip("imageio_ffmpeg", reason="the mp4 extra (imageio-ffmpeg) is not installed")
    code, _, _ = run_cli(
        capsys,
        "run",
        "--mp4",
        "--no-report",
        "--no-plots",
        "--t-final",
        "1",
        "--fps",
        "10",
        "--out",
        str(tmp_path / "m"),
    )
    data = (tmp_path / "m" / "animation.mp4").read_bytes()
    assert code == 0 and data[4:8] == b"ftyp"
    code, _, err = run_cli(capsys, "run", "--mp4", "--no-animation", "--out", str(tmp_path / "n"))
    assert code == 2 and "--mp4" in err


def test_rig_run_report_shows_effects(capsys, tmp_path):

    example = ROOT / "examples" / "lqg-rig.toml"
    out = tmp_path / "rig"
    code, _text, _ = run_cli(
        capsys,
        "run",
        "--config",
        str(example),
        "--no-animation",
        "--no-plots",
        "--t-final",
        "2",
        "--out",
        str(out),
    )
    html = (out / "report.html").read_text()
    assert code == 0 and "Limits and rig effects" in html and "counts_per_rev" in html
    m = json.loads((out / "metrics.json").read_text())
    assert m["controller"]["type"] == "lqg" and m["max_abs_u"] <= 30 + 1e-9


def test_design_params_mismatch(capsys, tmp_path):
    """[design_params]: the controller is designed on another model than the simulated plant."""
    cfg = tmp_path / "mismatch.toml"
    cfg.write_text(
        'name = "mismatch"\nt_final = 3.0\n[params]\nM = 0.9\n'
        '[design_params]\nM = 0.7\n[controller]\npreset = "paper-q2"\n'
    )
    code, _, _ = run_cli(capsys, "run", "--config", str(cfg), *NO_MEDIA, "--out", str(tmp_path / "a"))
    m = json.loads((tmp_path / "a" / "metrics.json").read_text())
    nominal = build_controller({"preset": "paper-q2"}, DoublePendulumCart(Params()).linearize())
    heavier = build_controller({"preset": "paper-q2"}, DoublePendulumCart(Params(M=0.9)).linearize())
    assert code == 0
    np.testing.assert_allclose(m["controller"]["K"], nominal.K[0], rtol=1e-10)
    assert not np.allclose(m["controller"]["K"], heavier.K[0], rtol=1e-3)
    assert m["linear_model"]["A"][1][2] == pytest.approx(DoublePendulumCart(Params()).linearize().A[1, 2])
    s = Scenario.from_toml(tmp_path / "a" / "scenario.toml")
    assert s.params.M == 0.9 and s.design_params.M == 0.7


def test_bad_controller_tables_and_values(capsys, tmp_path):
    bad = tmp_path / "c.toml"
    bad.write_text("controller = 3\n")
    for args in (
        ["run", "--controller-file", str(bad), *NO_MEDIA, "--out", str(tmp_path / "o")],
        ["analyze", "roa", "--controller-file", str(bad), "--grid", "3"],
    ):
        code, _, err = run_cli(capsys, *args)
        assert code == 2 and "controller must be a table" in err and err.count("\n") == 1
    cfg = tmp_path / "s.toml"
    cfg.write_text("u_max = true\n")
    code, _, err = run_cli(capsys, "run", "--config", str(cfg), *NO_MEDIA, "--out", str(tmp_path / "o"))
    assert code == 2 and "u_max" in err
    cfg.write_text('x0 = "abc"\n')
    code, _, err = run_cli(capsys, "run", "--config", str(cfg), *NO_MEDIA, "--out", str(tmp_path / "o"))
    assert code == 2 and "x0 must be 6 numbers" in err
    assert not (tmp_path / "o").exists()


def test_compare_plot_refuses_a_non_empty_folder(capsys, tmp_path):
    (tmp_path / "keep.txt").write_text("x")
    code, _, err = run_cli(capsys, "compare", "--plot", "--out", str(tmp_path), "--t-final", "1")
    assert code == 2 and "--force" in err and sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


# --- habits: the recorded command, exit codes, the last-resort handler, progress ----------


def test_recorded_command_is_mains_argv_not_sys_argv(capsys, tmp_path, monkeypatch):
    """Called from Python, run and tune record the argv given to main, shell-quoted."""
    monkeypatch.setattr(sys, "argv", ["pytest", "--caller's", "own", "line"])
    out = tmp_path / "with space" / "run"
    args = ["run", *NO_MEDIA, "--t-final", "1", "--out", str(out)]
    assert run_cli(capsys, *args)[0] == 0
    expected = "dipcontrol " + " ".join(shlex.quote(a) for a in args)
    assert json.loads((out / "metrics.json").read_text())["command"] == expected
    tuned = tmp_path / "tuned"
    args = ["tune", "--population", "4", "--generations", "1", "--json", "--out", str(tuned)]
    code, text, _ = run_cli(capsys, *args)
    expected = "dipcontrol " + " ".join(shlex.quote(a) for a in args)
    assert code == 0 and json.loads(text)["method"] == "pso"  # --method defaults to pso
    assert json.loads((tuned / "result.json").read_text())["command"] == expected
    assert (tuned / "tuned.toml").read_text().splitlines()[0] == f"# {expected}"


def _raise(exc):
    def handler(args):
        raise exc

    return handler


def test_internal_error_is_one_line_exit_1_without_debug(capsys, monkeypatch):
    monkeypatch.setattr("dipcontrol.cli.linearize.run", _raise(RuntimeError("boom\nsecond line")))
    code, out, err = run_cli(capsys, "linearize")
    assert code == 1 and out == "" and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("error: internal error: RuntimeError: boom second line; ")
    assert "--debug" in err and "report it" in err


def test_debug_shows_the_traceback(capsys, monkeypatch):
    monkeypatch.setattr("dipcontrol.cli.linearize.run", _raise(RuntimeError("boom")))
    code, _, err = run_cli(capsys, "--debug", "linearize")
    assert code == 1 and "Traceback (most recent call last)" in err
    assert err.splitlines()[-1].startswith("error: internal error: RuntimeError: boom")


def test_interrupt_exits_130(capsys, monkeypatch):
    monkeypatch.setattr("dipcontrol.cli.linearize.run", _raise(KeyboardInterrupt()))
    code, _, err = run_cli(capsys, "linearize")
    assert code == 130 and err == "error: interrupted\n"


def test_tune_progress_off_a_terminal_has_no_carriage_returns(capfd, tmp_path):
    code = main(["tune", "--population", "4", "--generations", "3", "--out", str(tmp_path / "t")])
    _, err = capfd.readouterr()
    assert code == 0 and "\r" not in err and "generation 3/3" in err


def test_progress_log_prints_at_most_one_line_every_few_seconds(monkeypatch):
    import io

    from dipcontrol.cli import tune as tune_cli
    from dipcontrol.tuning.search import Progress

    clock = iter(np.arange(0.0, 10.0, 0.1))  # 100 generations in 10 s
    monkeypatch.setattr(tune_cli.time, "monotonic", lambda: next(clock))
    stream = io.StringIO()
    log = tune_cli._ProgressLog(stream)
    for g in range(1, 101):
        log(Progress(g, 100, 4 * g, 1.0 / g, g / 10))
    log.close()
    lines = stream.getvalue().splitlines()
    assert "\r" not in stream.getvalue()
    assert len(lines) == 3 and lines[-1].startswith("generation 100/100")  # at 0 s, 5 s, the end


def test_progress_on_a_terminal_redraws_one_line():
    import io

    from dipcontrol.cli.tune import _ProgressLog
    from dipcontrol.tuning.search import Progress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    log = _ProgressLog(Terminal())
    for g in (1, 2):
        log(Progress(g, 2, 4 * g, 1.0, 0.1 * g))
    log.close()
    text = log.stream.getvalue()
    assert "\r" in text and text.endswith("\n")


# --- bounds, tried as a new user would -------------------------------------------------------

posix_only = pytest.mark.skipif(sys.platform == "win32", reason="needs /dev/zero and FIFOs")


@posix_only
@pytest.mark.parametrize(
    "command",
    [
        ["run", "--config", "{dir}"],
        ["run", "--config", "/dev/zero"],
        ["run", "--config", "{fifo}"],
        ["run", "--config", "{big}"],
        ["run", "--params", "/dev/zero"],
        ["run", "--controller-file", "/dev/zero"],
        ["run", "--controller-file", "{fifo}"],
        ["linearize", "--params", "{fifo}"],
        ["analyze", "roa", "--controller-file", "/dev/zero", "--grid", "3"],
    ],
)
def test_files_that_are_not_regular_or_too_large_exit_2(capsys, tmp_path, command):
    """No read that never ends: one error line, exit 2, nothing written."""
    (tmp_path / "dir").mkdir()
    os.mkfifo(tmp_path / "fifo")
    with open(tmp_path / "big.toml", "wb") as f:  # sparse: 11 MiB on paper, no disk used
        f.truncate(11 << 20)
    before = sorted(p.name for p in tmp_path.iterdir())
    args = [
        a.format(dir=tmp_path / "dir", fifo=tmp_path / "fifo", big=tmp_path / "big.toml") for a in command
    ]
    extra = [*NO_MEDIA, "--out", str(tmp_path / "o")] if command[0] == "run" else []
    code, out, err = run_cli(capsys, *args, *extra)
    assert code == 2 and out == "" and err.startswith("error: ") and err.count("\n") == 1
    assert ("not a regular file" in err) or ("larger than 10 MiB" in err)
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def new_user(tmp_path, *args, stdin=subprocess.DEVNULL, timeout=180):
    """``dipcontrol ARGS`` in a fresh process in ``tmp_path``, as someone at a shell would run
    it. Its address space is capped (POSIX) at what ``check_memory`` allows plus 2 GiB for the
    interpreter, so that a missing bound fails the test with a MemoryError instead of taking
    the machine's memory, while anything the bounds let through still fits."""
    from dipcontrol.validation import MEMORY_FRACTION, physical_memory

    cap = int(MEMORY_FRACTION * physical_memory()) + (2 << 30)

    def cap_memory():
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))

    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]),
    }
    proc = subprocess.run(
        [sys.executable, "-m", "dipcontrol", *args],
        cwd=tmp_path,
        env=env,
        stdin=stdin,
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=cap_memory if os.name == "posix" else None,
    )
    return proc.returncode, proc.stdout, proc.stderr


@posix_only
def test_params_from_a_pipe_on_stdin_exit_2(tmp_path):
    """``--params /dev/stdin`` with an open pipe that never ends: refused at once."""
    code, out, err = new_user(
        tmp_path, "linearize", "--params", "/dev/stdin", stdin=subprocess.PIPE, timeout=60
    )
    assert code == 2 and out == "" and err.startswith("error: ") and err.count("\n") == 1
    assert "not a regular file" in err


@pytest.mark.parametrize(
    "args",
    [
        ["run", "--t-final", "1e12", *NO_MEDIA, "--out", "o"],
        ["analyze", "roa", "--grid", "100000", "--out", "o"],
        ["analyze", "robustness", "--samples", "10000000000", "--out", "o"],
        ["tune", "--population", "100000000", "--out", "o"],
    ],
    ids=["run-t-final", "roa-grid", "robustness-samples", "tune-population"],
)
@pytest.mark.slow
def test_inputs_beyond_the_machine_exit_2_one_line_nothing_written(tmp_path, args):
    code, out, err = new_user(tmp_path, *args)
    assert err.startswith("error: ") and err.count("\n") == 1 and "internal error" not in err, err
    assert code == 2 and out == "" and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--mjcf", "/nonexistent.xml"], "/nonexistent.xml"),  # the plant flag is not ignored
        (["--sample-time", "0"], "sample_time must be > 0"),  # 0 is not "the default period"
    ],
)
def test_swingup_refuses_bad_plant_and_rig_flags_before_planning(tmp_path, capsys, args, needle):
    out = tmp_path / "o"
    assert main(["swingup", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err and err.count("\n") == 1
    assert not out.exists()


def test_shared_option_groups_are_declared_once_and_every_writer_has_them():
    """--out/--force/--json, the rig effects and the limits live in cli/common.py only."""
    from dipcontrol.cli import build_parser

    folder = ROOT / "src" / "dipcontrol" / "cli"
    for flag in ('"--out"', '"--force"', '"--u-max"', '"--x-max"'):
        holders = [p.name for p in folder.glob("*.py") if flag in p.read_text(encoding="utf-8")]
        assert holders == ["common.py"], (flag, holders)
    sub = build_parser()._subparsers._group_actions[0].choices
    for command in ("run", "swingup", "tune", "analyze", "compare"):
        dests = {a.dest for a in sub[command]._actions}
        assert {"out", "force", "json"} <= dests, command
    assert {"sample_time", "noise_std", "delay"} <= {a.dest for a in sub["swingup"]._actions}
    assert {"sample_time", "noise_std", "delay"} <= {a.dest for a in sub["analyze"]._actions}
    assert sub["analyze"].parse_args(["roa"]).delay == 0.0  # analyze's default, kept


@pytest.mark.slow
def test_swingup_report_is_titled_with_its_folder(capsys, tmp_path):
    """The swing-up report: the folder's name, the resolved options, the plan and the catch."""
    out = tmp_path / "swing-report"
    args = ["swingup", "--preset", "uniform-rods", "--T", "1.8", "--N", "40", "--starts", "1"]
    code, _text, _ = run_cli(capsys, *args, "--no-animation", "--out", str(out))
    html = (out / "report.html").read_text()
    assert code == 0 and "<h1>swing-report</h1>" in html and ".dipcontrol-" not in html
    assert "nonlinear plant, tracker tvlqr, from down-down" in html and "?" not in html.split("</p>")[0]
    assert "No signal metrics" not in html and "plan T" in html and "caught at" in html
    assert json.loads((out / "metrics.json").read_text())["kind"] == "swingup"
