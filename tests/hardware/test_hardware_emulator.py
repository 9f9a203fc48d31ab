"""The emulated board and plant, in this process (the protocol and the loop are tested elsewhere)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dipcontrol.errors import ConfigError
from dipcontrol.hardware.device import ARMED, WATCHDOG, DeviceConfig
from dipcontrol.hardware.emulator import Emulator, EmulatorConfig, Faults
from dipcontrol.model.params import Params
from dipcontrol.model.plant import DoublePendulumCart
from dipcontrol.sim.rig import RigEffects

QUIET = RigEffects()  # no noise, no lag, no delay


def _emulator(**config):
    """An emulator whose plant moves from its start (no hand holding it)."""
    rig = config.pop("rig", QUIET)
    x0 = config.pop("x0", None)
    config.setdefault("hold", False)
    return Emulator(Params(), DeviceConfig(), EmulatorConfig(**config), rig, x0)


def test_the_plant_between_the_stops_is_the_model():
    """A held force, 1 s, swinging below: the sub-stepped RK4 matches SciPy's DOP853 on the
    same dynamics (the cart stays inside the track)."""
    x0 = [0.0, 0.1, math.pi + 0.3, 0.0, math.pi - 0.2, 0.5]
    em = _emulator(x0=x0)
    em.arm()
    em.command(0.5)
    em.config = EmulatorConfig(watchdog=10.0)
    em.advance(1.0)
    plant = DoublePendulumCart(Params())
    ref = solve_ivp(
        lambda t, x: plant.dynamics(x, 0.5), (0, 1.0), x0, method="DOP853", rtol=1e-11, atol=1e-12
    )
    assert em.t == pytest.approx(1.0)
    assert np.abs(ref.y[0]).max() < 0.6
    assert np.allclose(em.x, ref.y[:, -1], atol=1e-6)


def test_an_undamped_end_stop_is_elastic():
    """With no damping the stop is a spring: the cart (links hanging, frictionless) leaves the
    stop with the plant's energy it came with, and no deeper than all of the energy above the
    hanging rest stored in the spring allows, d <= sqrt(2 (E - E_rest) / k)."""
    params = Params()
    plant = DoublePendulumCart(params)
    x0 = np.array([0.55, 0.5, math.pi, 0.0, math.pi, 0.0])
    em = Emulator(
        params, DeviceConfig(), EmulatorConfig(stop_damping=0.0, substep=1e-4, hold=False), QUIET, x0
    )
    e0 = plant.energy(x0).total
    deepest = 0.0
    while deepest == 0.0 or em.x[0] > 0.6:
        em.advance(em.t + 1e-4)
        deepest = max(deepest, em.x[0] - 0.6)
        assert em.t < 2.0
    assert plant.energy(em.x).total == pytest.approx(e0, rel=1e-6)
    e_rest = plant.energy([0.6, 0, math.pi, 0, math.pi, 0]).total
    assert 0 < deepest <= math.sqrt(2 * (e0 - e_rest) / 2e4)


def test_a_damped_end_stop_takes_energy_and_holds_the_cart_near_the_track_end():
    x0 = np.array([0.5, 1.0, math.pi, 0.0, math.pi, 0.0])
    em = _emulator(x0=x0)
    em.advance(1.0)
    assert em.x[0] < 0.6 + 0.005
    assert abs(em.x[1]) < 1.0


def test_the_watchdog_zeroes_latches_and_only_a_stop_clears_it():
    em = _emulator(watchdog=0.02)
    em.arm()
    em.command(3.0)
    em.advance(0.015)
    assert em.u == 3.0 and em.flags & ARMED
    em.advance(0.03)
    assert em.u == 0.0 and em.flags & WATCHDOG and not em.flags & ARMED
    assert em.t_trip == pytest.approx(0.0205, abs=1e-3)  # the first sub-step past 20 ms
    em.arm()
    assert not em.armed  # refused while latched
    assert not em.command(1.0) and em.u == 0.0
    em.disarm()
    em.arm()
    assert em.armed and em.command(1.0)


def test_delay_and_lag_of_the_drive():
    """A 4 ms delay, then a first-order lag of 10 ms: f(delay + tau) = u (1 - 1/e)."""
    rig = RigEffects(delay=0.004, actuator_tau=0.01)
    em = Emulator(Params(), DeviceConfig(), EmulatorConfig(substep=1e-4, watchdog=1.0), rig, None)
    em.arm()
    em.command(2.0)
    em.advance(0.0039)
    assert em.u == 0.0 and em.f == 0.0
    em.advance(0.014)
    assert em.f == pytest.approx(2.0 * (1 - math.exp(-1)), rel=1e-3)


def test_the_drive_clips_to_its_limit():
    em = Emulator(Params(), DeviceConfig(command_limit=5.0, newton_per_command=2.0), EmulatorConfig(), QUIET)
    em.arm()
    em.command(9.0)
    em.advance(0.001)
    assert em.command_value == 5.0 and em.u == 10.0 and em.saturated


def test_encoders_read_the_raw_offsets_and_quantise():
    table = DeviceConfig(counts_per_rev=1000, counts_per_metre=1000.0)
    em = Emulator(
        Params(),
        table,
        EmulatorConfig(raw_offsets=(10, 20, 30)),
        QUIET,
        [0.1234, 0, math.pi + 0.01, 0, math.pi, 0],
    )
    _, _, counts = em.sample()
    assert counts == [10 + 123, 20 + round(0.01 * 1000 / (2 * math.pi)), 30]


def test_scheduled_faults_push_freeze_and_reboot():
    faults = Faults(push_at=0.01, push=(2.0, -1.0), freeze_at=0.02, freeze_channel=2, reboot_at=0.03)
    em = _emulator(faults=faults, watchdog=1.0)
    em.arm()
    em.advance(0.0105)
    assert em.x[3] == pytest.approx(2.0, abs=0.1) and em.x[5] == pytest.approx(-1.0, abs=0.1)
    em.advance(0.02)
    frozen = em.sample()[2][2]
    em.advance(0.025)
    assert em.sample()[2][2] == frozen and em.x[4] != pytest.approx(math.pi, abs=1e-3)
    em.advance(0.0305)
    assert not em.armed and em.clock == pytest.approx(em.t - 0.03, abs=1e-9)


def test_bad_tables():
    with pytest.raises(ConfigError, match="probability"):
        Faults(drop=2.0)
    with pytest.raises(ConfigError, match=r"unknown emulator\.faults key"):
        EmulatorConfig.from_dict({"faults": {"explode": 1}})
    with pytest.raises(ConfigError, match="quantisation is the \\[device\\] table"):
        Emulator(Params(), DeviceConfig(), EmulatorConfig(), RigEffects(counts_per_rev=100))
