"""The hardware stack for any number of links: the frames, the [device] table, the emulator's
plant and the loop, for the cart-pole (N = 1) and the triple (N = 3).

The double's own tests (the other ``test_hardware_*`` files) are unchanged; here the same checks
run on N + 1 encoder channels. The balancing runs are lock-step, over UDP, the emulator in its
own process (``dipcontrol emulate --port 0 --lockstep``).
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from _hardware import EmulatorProcess, check_folder, write_scenario
from hypothesis import given
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from dipcontrol.errors import ConfigError
from dipcontrol.hardware import protocol as wire
from dipcontrol.hardware.device import DeviceConfig
from dipcontrol.hardware.emulator import Emulator, EmulatorConfig, Faults
from dipcontrol.hardware.loop import STATES
from dipcontrol.hardware.scenario import HilScenario
from dipcontrol.model.params import Params
from dipcontrol.model.plant import plant_for
from dipcontrol.sim.rig import RigEffects
from dipcontrol.workflows.hil import run_hil

PRESETS = {1: "cartpole", 3: "triple"}


# ---------------------------------------------------------------------- frames and the table
@pytest.mark.parametrize("n_links", [1, 3])
@given(data=st.data())
def test_a_state_frame_of_n_links_round_trips(n_links, data):
    """A STATE frame carries N + 1 counts (the cart, then the links) and decodes to the same
    flags, applied command and counts; its payload is 6 + 4 (N + 1) bytes (the documented layout)."""
    counts = data.draw(st.lists(st.integers(-(2**31), 2**31 - 1), min_size=n_links + 1, max_size=n_links + 1))
    flags = data.draw(st.integers(0, 0xFFFF))
    applied = data.draw(st.floats(-1e3, 1e3, width=32))
    frame = wire.Frame(wire.STATE, 7, 123456, wire.state_payload(flags, applied, counts))
    raw = wire.encode(frame)
    assert len(raw) == 18 + 6 + 4 * (n_links + 1) + 4
    assert wire.parse_state(wire.decode(raw).payload) == (flags, applied, tuple(counts))


@pytest.mark.parametrize("n_links", [1, 3])
def test_the_hello_declares_the_channel_count(n_links):
    """The emulator of N links answers HELLO with ``n_channels`` = N + 1 and samples that many."""
    params = Params.preset(PRESETS[n_links])
    em = Emulator(params, DeviceConfig.for_links(n_links), EmulatorConfig(), RigEffects())
    info = wire.parse_info(wire.info_payload(**{**dict.fromkeys(wire.INFO_FIELDS, 0), **em.info()}))
    assert info["n_channels"] == n_links + 1
    assert len(em.sample()[2]) == n_links + 1


@pytest.mark.parametrize("n_links", [1, 3])
def test_counts_to_si_of_n_links_by_hand(n_links):
    """4096 counts per rev, hanging reference: link i turned by i quarter turns reads
    pi + i pi / 2; the cart's 1000 counts at 10000 per metre are 0.1 m; back to the counts."""
    table = DeviceConfig.from_dict({"zero_offsets": [500] + [0] * n_links}, n_links)
    counts = [1500] + [1024 * i for i in range(1, n_links + 1)]
    y = table.measurement(counts)
    assert np.allclose(y, [0.1] + [math.pi + i * math.pi / 2 for i in range(1, n_links + 1)], atol=1e-12)
    assert np.array_equal(table.counts(y), counts)


def test_a_table_of_another_length_is_a_one_line_error():
    with pytest.raises(ConfigError, match="3 channels but the plant has 1 link"):
        HilScenario(params=Params.preset("cartpole"), device=DeviceConfig())
    with pytest.raises(ConfigError, match="4 entries each"):
        HilScenario.from_dict(
            {"params": {"preset": "triple"}, "device": {"signs": [1, 1, 1], "zero_offsets": [0, 0, 0]}}
        )
    with pytest.raises(ConfigError, match="noise_std has 3 entries"):
        Emulator(Params.preset("triple"), DeviceConfig.for_links(3), rig=RigEffects(noise_std=(0, 0, 0)))


@pytest.mark.parametrize("n_links", [1, 3])
def test_the_scenario_sizes_itself_from_the_params(n_links):
    scenario = HilScenario.from_dict({"params": {"preset": PRESETS[n_links]}, "setpoint": 0.1})
    assert scenario.x0 == (0.0,) * (2 * n_links + 2)  # the pose the loop waits for: upright
    swingup = HilScenario.from_dict({"params": {"preset": PRESETS[n_links]}, "swingup": {}})
    assert swingup.x0 == (0.0, 0.0) + (math.pi, 0.0) * n_links and swingup.device.pose == "hanging"
    assert scenario.device.n_channels == n_links + 1 and len(scenario.rig.noise_std) == n_links + 1
    assert np.array_equal(scenario.x_ref, [0.1] + [0.0] * (2 * n_links + 1))


# ---------------------------------------------------------------------- the emulator's plant
@pytest.mark.parametrize("n_links", [1, 3])
def test_the_emulated_chain_between_the_stops_is_the_model(n_links):
    """A held force, 0.5 s, swinging below: the sub-stepped RK4 of N links matches SciPy's
    DOP853 on the same dynamics; a push steps every link's speed."""
    params = Params.preset(PRESETS[n_links])
    x0 = np.array([0.0, 0.1] + [math.pi + 0.2, 0.3] * n_links)
    em = Emulator(
        params, DeviceConfig.for_links(n_links), EmulatorConfig(watchdog=10.0, hold=False), RigEffects(), x0
    )
    em.arm()
    em.command(0.5)
    em.advance(0.5)
    plant = plant_for(params)
    ref = solve_ivp(
        lambda t, x: plant.dynamics(x, 0.5), (0, 0.5), x0, method="DOP853", rtol=1e-11, atol=1e-12
    )
    assert np.abs(ref.y[0]).max() < 0.6
    assert np.allclose(em.x, ref.y[:, -1], atol=1e-6)
    pushed = Emulator(
        params, DeviceConfig.for_links(n_links), EmulatorConfig(faults=Faults(push_at=0.0, push=3.0))
    )
    pushed.advance(0.0)
    assert np.allclose(pushed.x[3::2], 3.0)


# ---------------------------------------------------------------------- the loop, over UDP
def _balance_tables(n_links: int) -> dict:
    """Balancing from 1.1 deg on every link with the paper's Q1 LQR on filtered differences. The
    triple's LQR asks up to ~60 N on the emulator's noisy encoders (``simulate`` with the same rig
    effects: it falls within 10 s at a 20 N drive and balances at 100 N), so its drive is 100 N."""
    drive = 100.0 if n_links == 3 else 20.0
    return {
        "name": f"balance-{PRESETS[n_links]}",
        "params": {"preset": PRESETS[n_links]},
        "x0": [0.0, 0.0] + [0.02, 0.0] * n_links,
        "device": {"zero_on_arm": False, "command_limit": drive},
        "limits": {"u_max": drive},
        "hil": {"rate": 500.0, "duration": 3.0, "start": "upright", "velocity_tau": 0.01},
        "controller": {"preset": "paper-q1"},
    }


@pytest.mark.slow
@pytest.mark.parametrize("n_links", [1, 3])
def test_the_loop_balances_n_links_over_the_emulator(tmp_path, n_links):
    """Lock-step, the emulator in its own process over UDP: the LQR on filtered differences
    balances the cart-pole and the triple from a 1.1 deg tilt of every link for 3 s; every
    force the loop demanded is python-control's LQR gain on the logged estimate, and the run
    folder's tables have N links."""
    tables = _balance_tables(n_links)
    path = write_scenario(tmp_path / "scenario.toml", tables)
    scenario = HilScenario.from_dict(tables)
    with EmulatorProcess(path, lockstep=True) as emu:
        run = run_hil(scenario, emu.url, tmp_path / "run")
    m = check_folder(tmp_path / "run")
    assert m["status"] == "stopped" and m["message"] == "end of the run (3 s)"
    rec = run.record
    assert rec.y.shape[1] == n_links + 1 and rec.x_hat.shape[1] == 2 * n_links + 2
    running = (rec.state == STATES.index("running")) & np.isfinite(rec.u)
    assert np.count_nonzero(running) > 1400
    assert np.all(np.abs(rec.y[running, 1:]) < 0.1) and np.all(np.abs(rec.y[running, 0]) < 0.3)
    lin = plant_for(Params.preset(PRESETS[n_links])).linearize()
    q = [1.0] * (2 * n_links + 2)  # paper-q1: Q = I, R = 1
    K, _, _ = control.lqr(lin.A, lin.B, np.diag(q), 1.0)
    law = -(rec.x_hat[running] @ np.asarray(K)[0])
    assert np.allclose(rec.u_demand[running], law, rtol=0, atol=1e-6)
    header = (tmp_path / "run" / "trajectory.csv").read_text(encoding="utf-8").splitlines()[0]
    assert header.split(",")[-(n_links + 2) :] == [
        "x_measured",
        *(f"theta{i}_measured" for i in range(1, n_links + 1)),
        "state",
    ]
    assert f"theta{n_links}dot" in header and f"theta{n_links + 1}" not in header


@pytest.mark.slow
def test_a_device_of_another_channel_count_is_refused_before_arming(tmp_path):
    """A triple's emulator (4 channels) and a double's scenario (3): the loop refuses it in one
    line before arming, and the board never took a command."""
    path = write_scenario(tmp_path / "scenario.toml", _balance_tables(3))
    tables = {k: v for k, v in _balance_tables(3).items() if k not in ("params", "x0")}
    double = HilScenario.from_dict(tables)  # the default plant: the double
    refused = pytest.raises(ConfigError, match="declares 4 encoder channels but the \\[device\\] table has 3")
    with EmulatorProcess(path, lockstep=True) as emu, refused:
        run_hil(double, emu.url, tmp_path / "run")
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_the_cartpole_swings_up_over_the_emulator_as_in_simulate(tmp_path):
    """From hanging, the plan's TVLQR on an EKF at 500 Hz for one link, lock-step over UDP,
    under the emulator's default rig effects: caught, as the same scenario in ``simulate`` is."""
    from dipcontrol.workflows.hil import build_controller_for, outcome, simulate_like

    tables = {
        "name": "swingup-cartpole",
        "params": {"preset": "cartpole"},
        "hil": {"duration": 4.0, "start": "hanging"},
        "limits": {"x_limit": 0.55},
        "swingup": {"T": 2.0},
    }
    scenario = HilScenario.from_dict(tables)
    built = build_controller_for(scenario)  # planned from hanging: (0, 0, pi, 0)
    assert np.allclose(built.plan.x[0], [0.0, 0.0, math.pi, 0.0], atol=1e-9)
    path = write_scenario(tmp_path / "scenario.toml", tables)
    with EmulatorProcess(path, lockstep=True) as emu:
        run = run_hil(scenario, emu.url, tmp_path / "run", built=built)
    hil = run.metrics["outcome"]
    sim = outcome(simulate_like(scenario, built), built.x_goal)
    assert run.record.status == "stopped" and hil["status"] == sim["status"] == "stabilized"
    assert abs(hil["t_caught"] - sim["t_caught"]) < 0.5 and hil["t_caught"] < 3.0
    assert hil["max_abs_x"] < 0.55
    check_folder(tmp_path / "run")
