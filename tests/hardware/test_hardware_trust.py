"""Issue 25, a rig path a user can trust: signals in every phase, the emulator's hand, the
readings checked in full, real-time scheduling and the smaller one-line errors.

Each device is the emulator in its own process over a real UDP socket (lock-step where the
timing is not the point) or a raw socket that plays a silent board; each signal is sent at a
phase the test sees (a line on the loop's stderr, a frame on the socket), never after a fixed
sleep, and nothing asserts a wall-clock figure.
"""

from __future__ import annotations

import json
import math
import os
import select
import signal
import sys

import numpy as np
import pytest
from _hardware import (
    TIMEOUT,
    Client,
    EmulatorProcess,
    check_folder,
    hil_process,
    spawn,
    wait_for,
    write_scenario,
)

from dipcontrol.cli import main
from dipcontrol.hardware import protocol as wire
from dipcontrol.hardware.device import ARMED, DeviceConfig
from dipcontrol.hardware.emulator import Emulator, EmulatorConfig
from dipcontrol.hardware.scenario import HilScenario
from dipcontrol.hardware.transport import UdpTransport
from dipcontrol.model.params import Params
from dipcontrol.workflows.hil import run_hil

pytestmark = pytest.mark.slow

BALANCE = {
    "name": "trust",
    "x0": [0.0, 0.0, 0.03, 0.0, 0.03, 0.0],
    "device": {"zero_on_arm": False, "pose": "hanging"},
    "hil": {"rate": 500.0, "duration": 1.0},
}
SWINGUP = {
    "name": "trust-swingup",
    "device": {"zero_on_arm": True},
    "hil": {"start": "hanging"},
    "swingup": {},
}


_BUFFERS: dict[int, bytes] = {}


def _wait_line(proc, text: str) -> list[str]:
    """Read ``proc``'s stderr (its raw pipe, no buffered reader between select and the bytes)
    until a line holds ``text``; the lines read (fail if the process ends first)."""
    fd = proc.stderr.fileno()
    lines: list[str] = []
    while True:
        buffer = _BUFFERS.get(proc.pid, b"")
        while b"\n" in buffer:
            line, buffer = buffer.split(b"\n", 1)
            _BUFFERS[proc.pid] = buffer
            lines.append(line.decode())
            if text in lines[-1]:
                return lines
        ready, _, _ = select.select([fd], [], [], TIMEOUT)
        chunk = os.read(fd, 65536) if ready else b""
        if not chunk:
            raise AssertionError(f"no line with {text!r} before the loop ended: {lines}")
        _BUFFERS[proc.pid] = buffer + chunk


def _run(tmp_path, tables, **kwargs):
    path = write_scenario(tmp_path / "scenario.toml", tables)
    with EmulatorProcess(path, lockstep=True) as emu:
        return run_hil(HilScenario.from_dict(tables), emu.url, tmp_path / "run", **kwargs)


# ---------------------------------------------------------------------- signals
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_planning_aborts_at_once_with_nothing_armed(tmp_path, sig):
    """IPOPT swallows the signal inside a solve: the plan stops all the same, the board is never
    armed nor commanded, the exit is 128 + the signal with one error line and no folder."""
    path = write_scenario(tmp_path / "scenario.toml", SWINGUP)
    with EmulatorProcess(path, lockstep=True) as emu:
        loop = hil_process(emu.url, path, tmp_path / "run")
        _wait_line(loop, "planning the swing-up")
        os.kill(loop.pid, sig)
        _, err = loop.communicate(timeout=TIMEOUT)
        client = Client(emu.port)
        info, (flags, _, _) = client.info(), client.state()
        client.close()
    assert loop.returncode == 128 + sig, err
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert errors == [
        f"error: interrupted by {'SIGINT (Ctrl-C)' if sig == signal.SIGINT else 'SIGTERM'} "
        "before arming: nothing was armed or commanded"
    ]
    assert "Traceback" not in err and info["commands"] == 0 and not flags & ARMED
    assert not (tmp_path / "run").exists()


def test_a_signal_during_the_handshake_aborts_before_any_arm_or_command(tmp_path):
    """A board that does not answer yet: SIGTERM while ``hil`` greets it exits 143 at once, and
    the board got nothing but greetings (HELLO)."""
    board = UdpTransport("127.0.0.1", 0, bind=True)
    try:
        path = write_scenario(tmp_path / "scenario.toml", BALANCE)
        loop = hil_process(f"udp://127.0.0.1:{board.port}", path, tmp_path / "run")
        first = wait_for(lambda: board.receive(0.5), "the loop's HELLO")
        os.kill(loop.pid, signal.SIGTERM)
        _, err = loop.communicate(timeout=TIMEOUT)
        kinds = {first[0].type}
        while (got := board.receive(0.0)) is not None:
            kinds.add(got[0].type)
    finally:
        board.close()
    assert loop.returncode == 143, err
    assert err.strip().splitlines()[-1].startswith("error: interrupted by SIGTERM before arming")
    assert kinds == {wire.HELLO} and not (tmp_path / "run").exists()


def test_sigterm_then_sigint_while_running_still_writes_the_folder_naming_sigterm(tmp_path):
    """SIGTERM while running starts the safe stop; a SIGINT during it (sent once the loop says
    it stopped) cannot interrupt writing the folder, which is complete and names SIGTERM."""
    tables = {**BALANCE, "hil": {"rate": 500.0, "duration": 600.0, "start": "now"}}
    path = write_scenario(tmp_path / "scenario.toml", tables)
    with EmulatorProcess(path, lockstep=True) as emu:
        loop = hil_process(emu.url, path, tmp_path / "run")
        _wait_line(loop, "running: start condition met")
        os.kill(loop.pid, signal.SIGTERM)
        _wait_line(loop, "stopped: interrupted by SIGTERM")
        os.kill(loop.pid, signal.SIGINT)
        out, err = loop.communicate(timeout=TIMEOUT)
        client = Client(emu.port)
        flags, applied, _ = client.state()
        client.close()
    assert loop.returncode == 143, err
    assert not flags & ARMED and applied == 0.0
    m = check_folder(tmp_path / "run")
    assert m["status"] == "stopped" and m["message"] == "interrupted by SIGTERM"
    assert "Ctrl-C" not in out + err and "error" not in err


# ---------------------------------------------------------------------- the emulator's hand
def test_the_emulator_holds_the_links_until_the_first_command():
    """Held: the plant stays at its start pose at rest, armed or not, until a command; then it
    falls. ``hold = false``: it falls from the start."""
    x0 = [0.0, 0.0, 0.03, 0.5, 0.03, 0.0]
    held = Emulator(Params(), DeviceConfig(), EmulatorConfig(watchdog=10.0), None, x0)
    free = Emulator(Params(), DeviceConfig(), EmulatorConfig(watchdog=10.0, hold=False), None, x0)
    for em in (held, free):
        em.advance(0.5)
    assert np.array_equal(held.x, [0.0, 0.0, 0.03, 0.0, 0.03, 0.0]) and abs(free.x[2]) > 0.3
    held.arm()
    held.advance(1.0)
    assert np.array_equal(held.x[2::2], [0.03, 0.03])  # armed, no command yet: still held
    held.command(0.0)
    held.advance(1.5)
    assert abs(held.x[2]) > 0.3  # let go


def test_the_bare_pair_balances(tmp_path):
    """``dipcontrol emulate --port 0`` and ``dipcontrol hil --device URL --duration 2``, nothing
    else: the emulator starts at the pose the loop waits for, and the run ends stabilized."""
    emu = spawn([sys.executable, "-m", "dipcontrol", "emulate", "--port", "0", "--lockstep"])
    ready, _, _ = select.select([emu.stdout], [], [], TIMEOUT)
    url = "udp://127.0.0.1:" + emu.stdout.readline().split()[1].rsplit(":", 1)[1] if ready else ""
    code = main(["hil", "--device", url, "--duration", "2", "--out", str(tmp_path / "run"), "--no-plots"])
    emu.kill()
    m = json.loads((tmp_path / "run" / "metrics.json").read_text(encoding="utf-8"))
    assert code == 0 and m["message"] == "end of the run (2 s)" and m["outcome"]["status"] == "stabilized"


def test_the_documented_emulator_holds_its_start_pose_in_real_time(tmp_path):
    """``emulate --config examples/hil/balance.toml`` in real time: until the loop commands it,
    the links stay at x0 (1.7 deg), however long the loop takes to start."""
    from _helpers import ROOT

    with EmulatorProcess(ROOT / "examples" / "hil" / "balance.toml") as emu:
        client = Client(emu.port)
        first = client.state()[2]
        wait_for(lambda: client.info()["received"] > 200, "many frames", every=0.001)
        last = client.state()[2]
        client.close()
    table = DeviceConfig(zero_on_arm=False)
    for counts in (first, last):
        assert np.allclose(table.measurement(counts)[1:], [0.03, 0.03], atol=0.01)


def test_the_loop_says_what_is_missing_while_it_waits(tmp_path):
    """Hanging, waiting for upright: once a second of loop time, the line that says so."""
    tables = {
        "x0": [0.0, 0.0, math.pi, 0.0, math.pi, 0.0],
        "device": {"pose": "hanging"},
        "hil": {"start": "upright", "wait_timeout": 2.5},
        "controller": {"type": "gain", "K": [0.0] * 6},
    }
    lines: list[str] = []
    _run(tmp_path, tables, notify=lines.append)
    hints = [line for line in lines if line.startswith("waiting for the start condition (upright): ")]
    assert len(hints) == 2  # at 1 s and 2 s
    assert hints[0].endswith(
        "link 1 is 180 deg from upright: lift it; link 2 is 180 deg from upright: lift it"
    )


def _check_report(folder, status: str, style: str) -> None:
    """report.html: titled with the scenario's name, the status badge of its kind (a normal
    end green, a fault red), no "stabilized" beside a fault, one number format for the timing."""
    import re

    html = (folder / "report.html").read_text(encoding="utf-8")
    assert "<h1>trust</h1>" in html
    assert f'<span class="badge {style}">{status}</span>' in html
    if status == "fault":
        assert "stabilized" not in html.split("<h2>Events</h2>")[0]
    timing = html.split("<h2>Timing</h2>")[1].split("</table>")[0]
    cells = [c for c in re.findall(r"<td>([^<]*)</td>", timing) if c[:1].isdigit()]  # not the labels
    assert cells and all(re.fullmatch(r"\d+\.\d{3}", c) for c in cells), cells


# ---------------------------------------------------------------------- readings checked in full
@pytest.mark.parametrize(
    ("faults", "cause"),
    [
        ({"nan_at": 0.5}, "a reading that is not finite: applied command = nan"),
        ({"jump_at": 0.5, "jump": [0, 500, 0]}, "encoder jump: link 1 moved 500 counts in 2.0 ms"),
    ],
)
def test_a_bad_reading_latches_a_fault_with_its_cause(tmp_path, faults, cause):
    run = _run(tmp_path, {**BALANCE, "emulator": {"faults": faults}})
    m = check_folder(tmp_path / "run")
    assert m["status"] == "fault" and m["message"].startswith(cause), m["message"]
    assert np.isnan(run.record.u[-1])  # the bad reading sent no command
    assert m["outcome"]["status"] == "faulted"  # what ran before the fault is no result
    _check_report(tmp_path / "run", "fault", "bad")


def test_counters_that_wrap_around_are_unwrapped(tmp_path):
    """The cart's 32-bit counter at its largest value at x = 0: its noise wraps it at once, and
    the run is the very run of a counter far from its wrap (the same noise draws)."""
    top = 2**31 - 1
    runs = []
    for offset in (top, 0):
        tables = {
            **BALANCE,
            "device": {"zero_on_arm": False, "pose": "hanging", "zero_offsets": [offset, 0, 0]},
            "emulator": {"raw_offsets": [offset, 0, 0]},
        }
        (tmp_path / str(offset)).mkdir()
        runs.append(_run(tmp_path / str(offset), tables))
        m = check_folder(tmp_path / str(offset) / "run")
        assert m["status"] == "stopped" and m["message"] == "end of the run (1 s)"
    assert np.array_equal(runs[0].record.y, runs[1].record.y)
    _check_report(tmp_path / "0" / "run", "stopped", "ok")


# ---------------------------------------------------------------------- real time
def _refuse(monkeypatch):
    from dipcontrol.hardware import realtime

    def refused(*args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refused)
    monkeypatch.setattr(os, "sched_setaffinity", lambda pid, cpus: None)  # never pin the suite
    monkeypatch.setattr(realtime, "lock_memory", lambda: "")


def test_a_refused_rt_is_one_line_and_nothing_is_armed(tmp_path, capsys, monkeypatch):
    """``hil --rt`` refused: exit 2, one line, the board never armed nor commanded; with
    ``--rt-optional`` the run goes on at normal priority and records the refusal."""
    _refuse(monkeypatch)
    path = write_scenario(tmp_path / "scenario.toml", {**BALANCE, "hil": {"duration": 0.2}})
    with EmulatorProcess(path, lockstep=True) as emu:
        args = ["hil", "--device", emu.url, "--config", str(path), "--no-plots", "--rt", "30"]
        code = main([*args, "--out", str(tmp_path / "refused")])
        err = capsys.readouterr().err
        client = Client(emu.port)
        info = client.info()
        client.close()
        assert code == 2 and info["commands"] == 0 and not (tmp_path / "refused").exists()
        assert err.count("\n") == 1 and err.startswith("error: real-time scheduling refused: SCHED_FIFO 30")
        code = main([*args, "--rt-optional", "--out", str(tmp_path / "run")])
    m = check_folder(tmp_path / "run")
    assert code == 0 and m["realtime"]["requested"] and m["realtime"]["policy"] == "SCHED_OTHER"
    assert m["realtime"]["refused"].startswith("SCHED_FIFO 30 (Operation not permitted)")


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler") or os.geteuid() != 0, reason="needs root on Linux")
def test_rt_runs_the_loop_at_fifo_priority_and_records_it(tmp_path):
    path = write_scenario(tmp_path / "scenario.toml", {**BALANCE, "hil": {"duration": 0.2}})
    with EmulatorProcess(path, lockstep=True) as emu:
        loop = hil_process(emu.url, path, tmp_path / "run", "--rt", "10", "--no-plots")
        _, err = loop.communicate(timeout=TIMEOUT)
    assert loop.returncode == 0, err
    got = check_folder(tmp_path / "run")["realtime"]
    assert got["policy"] == "SCHED_FIFO" and got["priority"] == 10 and got["memory_locked"]
    assert len(got["cpus"]) == 1 and got["refused"] == ""


# ---------------------------------------------------------------------- one-line errors
@pytest.mark.parametrize("port", ["70000", "-5"])
def test_emulate_refuses_a_port_out_of_range(capsys, port):
    code = main(["emulate", "--port", port])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "takes a UDP port from 0 to 65535" in err


def test_leaderboard_help_names_the_json_it_writes(capsys):
    with pytest.raises(SystemExit):
        main(["leaderboard", "--help"])
    assert "leaderboard.json" in " ".join(capsys.readouterr().out.split())


def test_a_config_error_names_its_table_and_file(tmp_path, capsys):
    path = write_scenario(tmp_path / "bad.toml", {"hil": {"rate": "fast"}})
    code = main(["hil", "--device", "udp://127.0.0.1:9", "--config", str(path)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith(f"error: {path}: [hil] rate ")
    code = main(["emulate", "--port", "0", "--config", str(path)])
    assert code == 2 and f"{path}: [hil] rate " in capsys.readouterr().err
