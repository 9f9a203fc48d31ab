"""The six fault tests of the hardware loop, each against the emulator in its own process.

The emulator runs as ``dipcontrol emulate --port 0`` over a real UDP socket; the loop runs in
this process (lock-step logic) or as ``dipcontrol hil`` in another (Ctrl-C, SIGKILL, restart).
Nothing asserts a wall-clock figure: every wait has a generous timeout and the assertions are
on behaviour (the fault latched, the force is zero, the folder is complete); the latencies
are measured by ``benchmarks/bench_hil.py``.
"""

from __future__ import annotations

import signal
import subprocess

import numpy as np
import pytest
from _hardware import TIMEOUT, Client, EmulatorProcess, check_folder, hil_process, wait_for, write_scenario

from dipcontrol.control.state_feedback import LQR
from dipcontrol.hardware import protocol as wire
from dipcontrol.hardware.device import ARMED, WATCHDOG
from dipcontrol.hardware.scenario import HilScenario
from dipcontrol.model.params import Params
from dipcontrol.model.plant import DoublePendulumCart
from dipcontrol.workflows.hil import run_hil

pytestmark = pytest.mark.slow

#: balancing from a 1.7 deg tilt with the paper's Q1 LQR on filtered differences
BALANCE = {
    "name": "balance",
    "x0": [0.0, 0.0, 0.03, 0.0, 0.03, 0.0],
    "device": {"zero_on_arm": False},
    "hil": {"rate": 500.0, "duration": 2.0, "start": "upright", "velocity_tau": 0.01},
    "controller": {"preset": "paper-q1"},
}


def _scenario(tmp_path, **changes):
    tables = {**BALANCE, **changes}
    return write_scenario(tmp_path / "scenario.toml", tables), HilScenario.from_dict(tables)


def _wait_running(loop, client, commands):
    """Wait until the board has taken ``commands`` commands; fail at once if the loop ended."""

    def running():
        if loop.poll() is not None:
            raise AssertionError(f"the loop ended early: {loop.communicate()}")
        return client.info()["commands"] > commands

    wait_for(running, "the loop to be running")


def _transitions(metrics):
    return [(e["from"], e["to"]) for e in metrics["events"] if e["from"] != e["to"]]


def test_a_silent_emulator_faults_the_loop_as_stale(tmp_path):
    """The board stops answering at 0.5 s: the loop latches a stale-reading fault within its
    3 periods (counted in steps on the simulated clock), zeroes, disarms and writes the folder."""
    path, scenario = _scenario(tmp_path, emulator={"faults": {"silent_at": 0.5}})
    with EmulatorProcess(path, lockstep=True) as emu:
        run = run_hil(scenario, emu.url, tmp_path / "run")
    m = check_folder(tmp_path / "run", acknowledged=False)  # a silent board acknowledges nothing
    assert m["status"] == "fault" and m["message"].startswith("stale reading")
    assert _transitions(m)[-2:] == [("waiting", "running"), ("running", "fault")]
    rec = run.record
    valid = np.flatnonzero(np.isfinite(rec.t_device))
    # the fault latches at the first step more than 3 periods after the last valid reading
    assert rec.n - 1 - valid[-1] == 4
    assert np.all(np.isnan(rec.u[valid[-1] + 1 :]))  # no command without a reading


def test_b_a_killed_loop_leaves_the_force_to_the_watchdog(tmp_path):
    """SIGKILL the loop process mid-run (no finally runs): the board's watchdog zeroes the force,
    disarms and latches WATCHDOG; only a stop (disarm) clears it, and arming is refused before."""
    # the cart pressed against the end stop at +0.6 m by a spring law towards 0.7 m: a steady,
    # non-zero force. Real time on a loaded machine (two suites on two cores): the emulator's
    # answers can take several milliseconds, so the loop runs at 50 Hz and waits 90 % of a
    # period for each (a step without a reading sends no command), with a lax stale limit (5 s)
    # and watchdog (1 s), so that stalls of the loop or the emulator do not end the run first
    path, _ = _scenario(
        tmp_path,
        x0=[0.0, 0.0, np.pi, 0.0, np.pi, 0.0],
        setpoint=0.7,
        device={"zero_on_arm": True},
        controller={"type": "gain", "K": [30.0, 10.0, 0.0, 0.0, 0.0, 0.0]},
        limits={"x_limit": 0.65, "stale_periods": 250.0},
        hil={"rate": 50.0, "duration": 600.0, "start": "now", "read_timeout": 0.9},
        emulator={"watchdog": 1.0},
    )
    with EmulatorProcess(path) as emu:  # real time: the watchdog runs on the wall clock
        client = Client(emu.port)
        loop = hil_process(emu.url, path, tmp_path / "run")
        try:
            _wait_running(loop, client, 100)
            flags, applied, _ = client.state()
            assert flags & ARMED and applied > 1.0  # pressing on the stop
            loop.send_signal(signal.SIGKILL)
            loop.communicate(timeout=TIMEOUT)
            flags, applied, _ = wait_for(
                lambda: (s := client.state()) and s[0] & WATCHDOG and s, "the watchdog"
            )
            assert applied == 0.0 and not flags & ARMED
            assert client.info()["watchdog_trips"] == 1
            flags, _, _ = client.state(wire.ARM)
            assert not flags & ARMED and flags & WATCHDOG  # latched: arming is refused
            flags, _, _ = client.state(wire.DISARM)
            assert not flags & WATCHDOG  # the stop command clears it
            flags, _, _ = client.state(wire.ARM)
            assert flags & ARMED
        finally:
            loop.kill()
            client.close()
    assert not (tmp_path / "run").exists()  # a killed process writes nothing half-made


def test_c_corrupted_duplicated_and_reordered_replies_are_rejected_and_never_acted_on(tmp_path):
    """Replies corrupted, duplicated and held back (reordered) at random: each kind is rejected
    and counted, every command the loop sent comes from a valid reading of that very step, and
    it is the controller's law of the logged estimate (recomputed from an LQR designed here)."""
    faults = {"corrupt": 0.02, "duplicate": 0.03, "reorder": 0.01, "seed": 3}
    path, scenario = _scenario(tmp_path, emulator={"faults": faults})
    with EmulatorProcess(path, lockstep=True) as emu:
        run = run_hil(scenario, emu.url, tmp_path / "run")
    m = check_folder(tmp_path / "run")
    assert m["status"] == "stopped" and m["message"] == "end of the run (2 s)"
    assert m["rejected"]["crc"] > 0 and m["rejected"]["duplicate"] > 0 and m["rejected"]["out_of_order"] > 0
    rec = run.record
    sent = np.isfinite(rec.command)
    assert np.all(np.isfinite(rec.t_device[sent]))  # a command only on a valid reading
    assert np.count_nonzero(~sent) > 0  # and some steps went without one
    running = sent & (rec.state == 3)
    K = LQR(DoublePendulumCart(Params()).linearize(), [1, 1, 1, 1, 1, 1], 1.0).K
    law = -(rec.x_hat[running] @ K[0])
    assert np.allclose(rec.u_demand[running], law, rtol=0, atol=1e-9)
    assert np.allclose(rec.u[running], np.clip(law, -20, 20), rtol=0, atol=1e-6)  # f32 on the wire
    t_dev = rec.t_device[np.isfinite(rec.t_device)]
    assert np.all(np.diff(t_dev) > 0)  # the readings acted on are in order


def test_d_a_crossed_limit_latches_and_the_force_stays_zero_until_a_new_arm(tmp_path):
    """A push of 60 rad/s on link 1 crosses the speed limit: the loop latches the fault (the
    raw counts' jump check sees it first) and stops; the board is left disarmed with zero force
    and refuses commands until it is armed."""
    path, scenario = _scenario(
        tmp_path,
        emulator={"faults": {"push_at": 1.0, "push": [60.0, 0.0]}},
        limits={"u_fault": 1e4, "speed_limit": 15.0},  # the speed limit trips, not the force limit
    )
    with EmulatorProcess(path, lockstep=True) as emu:
        run = run_hil(scenario, emu.url, tmp_path / "run")
        client = Client(emu.port)
        try:
            flags, applied, _ = client.state()
            assert not flags & ARMED and applied == 0.0
            client.command(5.0)
            assert client.state()[1] == 0.0  # refused: not armed
            client.state(wire.ARM)
            client.command(5.0)
            assert client.state()[1] == 5.0  # a new arm, and the drive takes commands again
        finally:
            client.close()
    m = check_folder(tmp_path / "run")
    assert m["status"] == "fault" and m["message"].startswith(("link speed limit", "encoder jump: link 1"))
    rec = run.record
    assert rec.t[-1] >= 0.9 and np.isnan(rec.u[-1])  # the faulted step sent no force


def test_e_ctrl_c_zeroes_disarms_and_writes_the_folder_with_the_reason(tmp_path):
    """SIGINT to ``dipcontrol hil``: exit 130, the board disarmed at zero force, and a complete
    folder whose last event is the interruption."""
    path, _ = _scenario(tmp_path, hil={"rate": 500.0, "duration": 600.0, "start": "now"})
    with EmulatorProcess(path, lockstep=True) as emu:
        client = Client(emu.port)
        loop = hil_process(emu.url, path, tmp_path / "run")
        try:
            _wait_running(loop, client, 200)
            loop.send_signal(signal.SIGINT)
            out, err = loop.communicate(timeout=TIMEOUT)
            assert loop.returncode == 130, err
            flags, applied, _ = client.state()
            assert not flags & ARMED and applied == 0.0
        finally:
            loop.kill()
            client.close()
    m = check_folder(tmp_path / "run")
    assert m["status"] == "stopped" and m["message"] == "interrupted by SIGINT (Ctrl-C)"
    assert "interrupted by SIGINT (Ctrl-C)" in out


@pytest.mark.parametrize("how", ["reboot", "process"])
def test_f_an_emulator_restart_mid_run_is_not_resumed(tmp_path, how):
    """The board restarts mid-run (rebooted in place, or its process killed and started again on
    the same port): the loop faults and does not arm the new board by itself."""
    if how == "reboot":
        path, scenario = _scenario(tmp_path, emulator={"faults": {"reboot_at": 1.0}})
        with EmulatorProcess(path, lockstep=True) as emu:
            run_hil(scenario, emu.url, tmp_path / "run")
            client = Client(emu.port)
            info = client.info()
            flags, applied, _ = client.state()
            client.close()
        m = check_folder(tmp_path / "run")
        assert m["status"] == "fault" and m["message"].startswith("the board rebooted: its clock went back")
        assert not flags & ARMED and applied == 0.0
        assert info["t_command_us"] == 0  # no command reached the rebooted board
        return
    path, _ = _scenario(tmp_path, hil={"rate": 500.0, "duration": 600.0, "start": "now"})
    first = EmulatorProcess(path, lockstep=True)
    client = Client(first.port)
    loop = hil_process(first.url, path, tmp_path / "run")
    try:
        _wait_running(loop, client, 200)
        first.proc.kill()
        first.proc.communicate(timeout=TIMEOUT)
        with EmulatorProcess(path, port=first.port, lockstep=True) as second:
            _, err = loop.communicate(timeout=TIMEOUT)
            assert loop.returncode == 0, err
            again = Client(second.port)
            assert again.info()["commands"] == 0  # the loop never commanded the new board
            flags, _, _ = again.state()
            assert not flags & ARMED
            again.close()
    finally:
        loop.kill()
        client.close()
        if first.proc.poll() is None:
            first.proc.kill()
    m = check_folder(tmp_path / "run", acknowledged=None)  # whether the new board was up by then
    # stale if the loop gave up before the new board came up, else the new board's clock went back
    assert m["status"] == "fault"
    assert m["message"].startswith(("stale reading", "the board rebooted: its clock went back"))


def test_the_report_command_rebuilds_a_hil_folder(tmp_path):
    """``dipcontrol report`` works on a hil folder: the timing section and the ending event."""
    path, scenario = _scenario(tmp_path, hil={"rate": 500.0, "duration": 0.5, "start": "upright"})
    with EmulatorProcess(path, lockstep=True) as emu:
        run_hil(scenario, emu.url, tmp_path / "run")
    (tmp_path / "run" / "report.html").unlink()
    done = subprocess.run(
        [*_python(), "-m", "dipcontrol", "report", str(tmp_path / "run")],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        env=_env(),
    )
    assert done.returncode == 0, done.stderr
    html = (tmp_path / "run" / "report.html").read_text(encoding="utf-8")
    assert "<h2>Timing</h2>" in html and "end of the run (0.5 s)" in html and "lock-step" in html


def _python():
    import sys

    return [sys.executable]


def _env():
    from _hardware import env

    return env()
