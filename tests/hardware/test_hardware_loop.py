"""The loop's logic against a lock-step emulator in its own process: arming, zeroing, waiting,
rates, the errors before arming, and the command line."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _hardware import Client, EmulatorProcess, check_folder, write_scenario

from dipcontrol.cli import main
from dipcontrol.errors import ConfigError
from dipcontrol.hardware.device import ARMED
from dipcontrol.hardware.loop import STATES
from dipcontrol.hardware.scenario import HilScenario
from dipcontrol.workflows.hil import run_hil

pytestmark = pytest.mark.slow

HANGING = [0.0, 0.0, math.pi, 0.0, math.pi, 0.0]
ZERO_LAW = {"type": "gain", "K": [0.0] * 6}


def _run(tmp_path, tables, **kwargs):
    path = write_scenario(tmp_path / "scenario.toml", tables)
    with EmulatorProcess(path, lockstep=True) as emu:
        run = run_hil(HilScenario.from_dict(tables), emu.url, tmp_path / "run", **kwargs)
        client = Client(emu.port)
        info, state = client.info(), client.state()
        client.close()
    return run, info, state


def test_arming_zeroes_at_the_hanging_pose_and_the_states_follow_in_order(tmp_path):
    """Raw encoder offsets unknown to the loop: zeroing on arming finds them (to a count), the
    first measurement is the hanging pose, and the run passes every state once, in order."""
    raw = [1234, -567, 89]
    tables = {
        "x0": HANGING,
        "device": {"zero_on_arm": True},
        "emulator": {"raw_offsets": raw},
        "hil": {"duration": 0.2, "start": "hanging"},
        "controller": ZERO_LAW,
    }
    run, info, (flags, applied, _) = _run(tmp_path, tables)
    rec = run.record
    assert np.all(np.abs(np.array(rec.offsets) - raw) <= 1)
    assert np.allclose(rec.y[0], [0.0, math.pi, math.pi], atol=2 * 2 * math.pi / 4096)
    order = [e[3] for e in rec.events if e[2] != e[3]]
    assert order == ["armed", "waiting", "running", "stopped"]
    assert rec.message == "end of the run (0.2 s)"
    assert np.all(rec.state == STATES.index("running"))  # at rest already: it runs from the first step
    # every step sent one command, and so did each zeroing read and the zero force on the way out
    assert not flags & ARMED and applied == 0.0 and info["commands"] == rec.n + 20 + 1
    check_folder(tmp_path / "run")


def test_zeroing_refuses_a_swinging_rig(tmp_path):
    tables = {
        "x0": [0, 0, math.pi, 2.0, math.pi, 0],
        "emulator": {"hold": False},  # swinging from the start, no hand holding it
        "hil": {"start": "hanging"},
        "controller": ZERO_LAW,
    }
    run, _, (flags, _, _) = _run(tmp_path, tables)
    assert run.record.status == "fault" and run.record.message.startswith(
        "the rig is not at rest while zeroing"
    )
    assert run.record.n == 0 and not flags & ARMED
    check_folder(tmp_path / "run")


def test_an_unmet_start_condition_stops_the_run_at_zero_force(tmp_path):
    tables = {
        "x0": HANGING,
        "device": {"pose": "hanging"},
        "hil": {"start": "upright", "wait_timeout": 0.1},
        "controller": ZERO_LAW,
    }
    run, _, _ = _run(tmp_path, tables)
    rec = run.record
    assert rec.status == "stopped" and "was not met in 0.1 s" in rec.message
    assert np.all(rec.u[np.isfinite(rec.u)] == 0.0) and np.isnan(rec.t_run)
    assert run.metrics["outcome"]["status"] == "not_run"


def test_a_controller_with_its_own_period_runs_every_kth_step(tmp_path):
    """A gain at 10 ms in a 2 ms loop: its force changes only every 5th step, held between."""
    tables = {
        "x0": [0.0, 0.0, 0.01, 0.0, 0.01, 0.0],
        "device": {"zero_on_arm": False},
        "hil": {"duration": 0.5, "start": "upright"},
        "controller": {"type": "gain", "K": [-1.0, -2.0, -40.0, -3.0, 60.0, 8.0], "sample_time": 0.01},
    }
    run, _, _ = _run(tmp_path, tables)
    rec = run.record
    running = np.flatnonzero(rec.state == STATES.index("running"))
    u = rec.u_demand[running]
    changes = np.flatnonzero(np.diff(u) != 0) + 1
    assert changes.size > 10 and np.all(changes % 5 == 0)


def test_designs_that_do_not_fit_the_loop_are_refused_before_arming(tmp_path):
    """An estimator at another period, and a lock-step board at another period: one-line
    errors, and the board was never armed or commanded."""
    lqg = {"type": "lqg", "Q": [1] * 6, "R": 1.0, "W": [1e-4] * 6, "V": [1e-6] * 3, "sample_time": 0.01}
    cases = [({"controller": lqg}, "the estimator runs at 0.01 s"), ({"hil": {"rate": 250.0}}, "lock-step")]
    for changes, match in cases:
        tables = {"x0": HANGING, **changes}
        path = write_scenario(tmp_path / "scenario.toml", tables)
        with EmulatorProcess(path, lockstep=True) as emu:
            with pytest.raises(ConfigError, match=match):
                run_hil(HilScenario.from_dict(tables), emu.url, tmp_path / "run")
            client = Client(emu.port)
            info = client.info()
            client.close()
        assert info["commands"] == 0 and info["received"] == 2  # the loop's greeting and ours, no more
        assert not (tmp_path / "run").exists()


def test_the_command_line(tmp_path, capsys):
    """``dipcontrol hil`` against a lock-step emulator prints the status and timing; without a
    board it exits 2 with one line and writes nothing."""
    tables = {
        "x0": [0.0, 0.0, 0.02, 0.0, 0.02, 0.0],
        "device": {"zero_on_arm": False},
        "hil": {"duration": 0.4, "velocity_tau": 0.01},
    }
    path = write_scenario(tmp_path / "scenario.toml", tables)
    with EmulatorProcess(path, lockstep=True) as emu:
        code = main(["hil", "--device", emu.url, "--config", str(path), "--out", str(tmp_path / "run")])
    out = capsys.readouterr().out
    assert code == 0 and "status: stopped (end of the run (0.4 s))" in out and "(lock-step)" in out
    m = check_folder(tmp_path / "run")
    assert m["controller"]["name"] == "paper-q1" and m["outcome"]["status"] in ("stabilized", "not_settled")
    code = main(["hil", "--device", f"udp://127.0.0.1:{emu.port}", "--out", str(tmp_path / "none")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: no device answers") and err.count("\n") == 1
    assert not (tmp_path / "none").exists()


def test_the_swing_up_catches_over_the_emulator_as_in_simulate(tmp_path):
    """From hanging, the plan's TVLQR on an EKF at 500 Hz, under the emulator's default rig
    effects (noise, counts, 2 ms actuator lag): caught, as the same scenario in ``simulate``
    (the same controller, rig effects at the loop's period) is."""
    from dipcontrol.workflows.hil import build_controller_for, outcome, simulate_like

    tables = {"name": "swingup", "hil": {"duration": 4.0, "start": "hanging"}, "swingup": {"T": 2.0}}
    scenario = HilScenario.from_dict(tables)
    built = build_controller_for(scenario)
    path = write_scenario(tmp_path / "scenario.toml", tables)
    with EmulatorProcess(path, lockstep=True) as emu:
        run = run_hil(scenario, emu.url, tmp_path / "run", built=built)
    hil = run.metrics["outcome"]
    sim = outcome(simulate_like(scenario, built), built.x_goal)
    assert run.record.status == "stopped" and hil["status"] == sim["status"] == "stabilized"
    assert abs(hil["t_caught"] - sim["t_caught"]) < 0.5 and hil["t_caught"] < 3.0
    assert hil["max_abs_x"] < 0.5 and abs(hil["max_abs_u"] - sim["max_abs_u"]) < 3.0
    check_folder(tmp_path / "run")


@pytest.mark.parametrize(
    ("controller", "every"),
    [
        ({"type": "nmpc"}, 10),  # 20 ms in a 2 ms loop: every 10th step, its solve inside it
        (
            {
                "type": "lqg",
                "Q": [1] * 6,
                "R": 1.0,
                "W": [1e-6, 1e-2, 1e-6, 1, 1e-6, 1],
                "V": [2.5e-9, 2.5e-7, 2.5e-7],
                "sample_time": 0.002,
            },
            1,
        ),
    ],
    ids=["nmpc", "lqg"],
)
def test_nmpc_and_lqg_balance_behind_the_same_contract(tmp_path, controller, every):
    """Built before arming, both balance over the emulator for 1.5 s from a 1.7 deg tilt; the
    NMPC's force changes only on its own samples (held between), the LQG's every step."""
    tables = {
        "x0": [0.0, 0.0, 0.03, 0.0, 0.03, 0.0],
        "device": {"zero_on_arm": False},
        "hil": {"duration": 1.5, "velocity_tau": 0.004},
        "controller": controller,
    }
    run, _, _ = _run(tmp_path, tables)
    rec = run.record
    assert rec.status == "stopped" and rec.message == "end of the run (1.5 s)"
    running = rec.state == STATES.index("running")
    assert np.all(np.abs(rec.y[running, 1:]) < 0.2) and np.all(np.abs(rec.y[running, 0]) < 0.3)
    changes = np.flatnonzero(np.diff(rec.u_demand[running]) != 0) + 1
    assert changes.size > 50 and np.all(changes % every == 0)


class _BrokenLaw:
    """A zero-force law of the contract that raises at 0.1 s (a bug in a user's controller)."""

    name = "broken"
    sample_time = None
    x_ref = np.zeros(6)
    u_eq = 0.0
    estimator = None
    weights = None

    def __call__(self, t, x):
        if t >= 0.1:
            raise ZeroDivisionError("a bug in the law")
        return 0.0

    def closed_loop_poles(self, model):
        return np.linalg.eigvals(model.A)

    def linear_law(self):
        return None

    def with_setpoint(self, x_ref):
        return self

    def describe(self):
        return {"type": "broken", "name": self.name}


def test_an_exception_in_the_loop_still_zeroes_disarms_and_writes_the_folder(tmp_path):
    """The controller raises mid-run: the board is disarmed at zero force, the folder is complete
    with the exception as the ending event, and the exception reaches the caller afterwards."""
    from dipcontrol.workflows.hil import HilController

    tables = {"x0": HANGING, "hil": {"duration": 1.0, "start": "now"}}
    path = write_scenario(tmp_path / "scenario.toml", tables)
    built = HilController(_BrokenLaw(), np.zeros(6))
    with EmulatorProcess(path, lockstep=True) as emu:
        with pytest.raises(ZeroDivisionError, match="a bug in the law"):
            run_hil(HilScenario.from_dict(tables), emu.url, tmp_path / "run", built=built)
        client = Client(emu.port)
        flags, applied, _ = client.state()
        client.close()
    assert not flags & ARMED and applied == 0.0
    m = check_folder(tmp_path / "run")
    assert m["status"] == "fault" and m["message"] == "exception: ZeroDivisionError: a bug in the law"
