"""The hardware loop in lock-step against the emulator (its own process, over UDP) and
``simulate`` configured as the emulator is give the same commands: one rig, every loop.

``simulate`` runs at the loop's period with the emulator's sub-step as its step, the emulator's
rig effects (noise, the ``[device]`` counts as quantisation, actuator lag), the noise drawn by
the one draw function from the same seed, one draw per reading. The loop's readings before the
run (the ARM reply and the zeroing reads, zero force) are samples of ``simulate`` too, so that
the plant and the noise stream line up; the controller's demand goes through the drive's units
rounded to float32, as the wire carries it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from _hardware import EmulatorProcess, write_scenario

from dipcontrol.hardware.device import DeviceConfig
from dipcontrol.hardware.loop import HilLoop
from dipcontrol.hardware.remote import RemoteDevice
from dipcontrol.hardware.scenario import HilScenario
from dipcontrol.model.plant import plant_for
from dipcontrol.sim import RigEffects, simulate
from dipcontrol.workflows.hil import build_controller_for

DURATION = 2.0  # s of balance
TILT = [0.0, 0.0, 0.02, 0.0, -0.01, 0.0]  # from a small tilt (it falls a little while zeroing)


@dataclass
class AsTheWireCarries:
    """The loop's controller as the emulator receives it, for ``simulate`` (the contract's members).

    Samples before ``start`` are the loop's readings before the run: zero force. From ``start`` on:
    the controller at the run's time, with zero velocities at the first reading (the loop has no
    earlier one to difference), its demand (recorded in ``demands``) clipped to ``u_max``, turned
    into drive units rounded to float32 and back into newtons by the ``[device]`` table.
    """

    inner: Any
    table: DeviceConfig
    u_max: float
    sample_time: float
    start: int
    demands: list[float] = field(default_factory=list)
    name: str = "as-the-wire-carries"
    u_eq: float = 0.0
    estimator: None = None
    weights: None = None

    @property
    def x_ref(self) -> np.ndarray:
        return self.inner.x_ref

    def __call__(self, t: float, x: np.ndarray) -> float:
        sample = round(t / self.sample_time)
        if sample < self.start:
            return 0.0
        if sample == self.start:
            x = x.copy()
            x[1::2] = 0.0
        demand = float(self.inner((sample - self.start) * self.sample_time, x))
        self.demands.append(demand)
        u = min(max(demand, -self.u_max), self.u_max)
        return self.table.force(float(np.float32(self.table.command(u))))

    def closed_loop_poles(self, model: Any) -> np.ndarray:
        return self.inner.closed_loop_poles(model)

    def linear_law(self) -> None:
        return None

    def with_setpoint(self, x_ref: Any) -> AsTheWireCarries:
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        return {"type": self.name}


@pytest.mark.parametrize("noise_std", [(0.0, 0.0, 0.0), (5e-5, 5e-4, 5e-4)], ids=["quiet", "noisy"])
def test_the_lockstep_loop_and_simulate_give_the_same_commands(tmp_path, noise_std):
    tables = {
        "x0": TILT,
        "rig": {"noise_std": list(noise_std), "actuator_tau": 0.002, "seed": 7},
        "device": {"zero_on_arm": False},
        "emulator": {"hold": False},  # the plant moves from x0 while zeroing, as in simulate
        # plain differences: the loop starts its estimate at the run, the simulator at its first sample
        "hil": {"duration": DURATION, "start": "now", "velocity_tau": 0.0},
    }
    scenario = HilScenario.from_dict(tables)
    built = build_controller_for(scenario)
    path = write_scenario(tmp_path / "scenario.toml", tables)
    with EmulatorProcess(path, lockstep=True) as emu:
        device = RemoteDevice(emu.url)
        device.open()
        try:
            loop = HilLoop(device, scenario.device, built.controller, scenario.limits, scenario.loop)
            record = loop.run()
        finally:
            device.close()
    assert record.message == f"end of the run ({DURATION:g} s)"
    running = np.isfinite(record.u_demand)
    demands = record.u_demand[running]
    assert demands.size == round(DURATION / scenario.loop.period) + 1

    P, dev, rig = scenario.loop.period, scenario.device, scenario.rig
    start = 1 + scenario.loop.zero_samples  # the ARM reply and the zeroing reads come first
    law = AsTheWireCarries(built.controller, dev, scenario.limits.u_max, P, start)
    effects = RigEffects(
        sample_time=P,
        noise_std=rig.noise_std,
        counts_per_rev=dev.counts_per_rev,
        cart_resolution=1.0 / dev.counts_per_metre,
        actuator_tau=rig.actuator_tau,
        seed=rig.seed,
    )
    simulate(
        plant_for(scenario.params),
        law,
        scenario.x0,
        (start + demands.size - 0.5) * P,
        method="rk4",
        dt=scenario.emulator.substep,
        effects=effects,
        fall_angle=None,
    )
    assert len(law.demands) == demands.size
    assert np.abs(demands).max() > 1.0  # a balance that works, not a quiet rig
    np.testing.assert_allclose(law.demands, demands, rtol=0, atol=1e-9)
