"""The hardware scenario file: one TOML for the emulator and for the loop (unknown keys are errors).

The plant's number of links N (``[params]``: a preset such as ``cartpole`` or ``triple``, or
``[[params.links]]``) sizes the rest: ``x0`` has 2 N + 2 entries, ``[rig]
noise_std`` N + 1 (default :func:`~dipcontrol.hardware.emulator.default_rig`), the ``[device]``
table's ``zero_offsets`` and ``signs`` N + 1 (default zeros and ones).

The defaults agree with each other: the emulator starts (and holds the links, see
``[emulator] hold``) at the pose the loop waits for, **upright** at rest when the start
condition is "upright" and there is no ``[swingup]``, else hanging at rest; the ``[device]``
table's ``pose`` (where zeroing on arming takes the offsets) defaults to that same pose. So the
bare ``dipcontrol emulate`` and the bare ``dipcontrol hil`` balance together. An error names
its table and the file (``scenario.toml: [hil] rate must be ...``). The double's file:

```toml
name = "hil-balance"
x0 = [0, 0, 0.0872664626, 0, 0.0872664626, 0]  # the emulator's initial state (default: the start pose)
setpoint = 0.0                 # the balancing controller's cart set-point, m

[params]                       # the plant (the emulator's, and the loop's design model)
preset = "habib-ayankoso"

[rig]                          # the emulator's effects; default default_rig(N)
noise_std = [5e-5, 5e-4, 5e-4] # m, rad, rad
actuator_tau = 0.002           # s
delay = 0.0                    # s

[device]                       # counts and drive units (dipcontrol.hardware.device.DeviceConfig)
counts_per_rev = 4096
counts_per_metre = 10000
zero_on_arm = false            # true: zero at arming, the links hanging at rest
zero_offsets = [0, 0, 0]

[emulator]                     # dipcontrol.hardware.emulator.EmulatorConfig
watchdog = 0.02                # s
track = 0.6                    # m, where the end stops begin
[emulator.faults]              # dipcontrol.hardware.emulator.Faults
drop = 0.0

[hil]                          # the loop (dipcontrol.hardware.loop.LoopConfig)
rate = 500                     # Hz
duration = 5                   # s running
start = "upright"              # or "hanging", "now"

[limits]                       # dipcontrol.hardware.loop.Limits
x_limit = 0.5                  # m
speed_limit = 40               # rad/s
u_max = 20                     # N

[controller]                   # as in a run scenario: a preset or a design table
preset = "paper-q1"             # the report's gains ask ~200 N at 2 deg: beyond a 20 N drive

[swingup]                      # instead of [controller]: plan from hanging, TVLQR + EKF
T = 2.0                        # plan duration, s (the plan's options of dipcontrol swingup)
```
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dipcontrol import validation as check
from dipcontrol.errors import ConfigError
from dipcontrol.formats import read_toml
from dipcontrol.hardware.device import DeviceConfig
from dipcontrol.hardware.emulator import EmulatorConfig, default_rig, hanging
from dipcontrol.hardware.loop import Limits, LoopConfig
from dipcontrol.io.scenario import rig_from_dict
from dipcontrol.model.params import Params
from dipcontrol.sim.rig import RigEffects

HANGING = hanging(2)
"""The double's hanging rest state (m, m/s, rad, rad/s, rad, rad/s): the emulator's default start."""
SWINGUP_KEYS = ("from", "T", "N", "starts", "seed", "u_max", "x_max")
"""Keys of the ``[swingup]`` table (the plan's options; see ``dipcontrol swingup``)."""
FILE_KEYS = (
    "name",
    "x0",
    "setpoint",
    "params",
    "rig",
    "device",
    "emulator",
    "hil",
    "limits",
    "controller",
    "swingup",
)
"""The top-level keys and tables of a hardware scenario file."""


MERGED_TABLES = ("hil", "limits", "device", "emulator", "rig")
"""Tables that :meth:`HilScenario.from_toml`'s ``changes`` update key by key (others replace)."""


def _table(cls: Any, data: Any, where: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"{where} must be a table")
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(f"unknown {where} key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


def _in_table(where: str, build: Any, *args: Any) -> Any:
    """``build(*args)``, its ConfigError prefixed with the table ``[where]``."""
    try:
        return build(*args)
    except ConfigError as exc:
        message = str(exc)
        raise ConfigError(message if message.startswith("[") else f"[{where}] {message}") from None


def start_pose(n_links: int, upright: bool) -> tuple[float, ...]:
    """The rest state (2 N + 2,) the loop waits for: every link upright (0) or hanging (pi)."""
    return (0.0,) * (2 * n_links + 2) if upright else hanging(n_links)


@dataclass(frozen=True)
class HilScenario:
    """A hardware-loop scenario: the plant, the rig, the device, the emulator and the loop.

    See the module docstring for the file; every field has the default of its table's class,
    sized to the plant's N links (``x0`` None: the start pose, :attr:`upright_start`; ``rig``
    None: :func:`default_rig`; ``device`` None: :meth:`DeviceConfig.for_links` at that pose).
    """

    name: str = "hil"
    params: Params = field(default_factory=Params)
    x0: tuple[float, ...] | None = None
    setpoint: float = 0.0
    rig: RigEffects | None = None
    device: DeviceConfig | None = None
    emulator: EmulatorConfig = field(default_factory=EmulatorConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    limits: Limits = field(default_factory=Limits)
    controller: dict[str, Any] = field(default_factory=lambda: {"preset": "paper-q1"})
    swingup: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        n = self.params.n_links
        x0 = check.state("x0", start_pose(n, self.upright_start) if self.x0 is None else self.x0, 2 * n + 2)
        object.__setattr__(self, "x0", tuple(float(v) for v in x0))
        if self.rig is None:
            object.__setattr__(self, "rig", default_rig(n))
        if self.device is None:
            pose = "upright" if self.upright_start else "hanging"
            object.__setattr__(self, "device", DeviceConfig.for_links(n, pose=pose))
        self.device.require_links(n)
        if not check.is_number(self.setpoint):
            raise ConfigError(f"setpoint must be a number (m), got {self.setpoint!r}")
        if self.swingup is not None:
            unknown = sorted(set(self.swingup) - set(SWINGUP_KEYS))
            if unknown:
                raise ConfigError(
                    f"unknown swingup key(s) {', '.join(unknown)}; known: {', '.join(SWINGUP_KEYS)}"
                )

    @property
    def upright_start(self) -> bool:
        """Whether the loop waits for upright (start "upright", no ``[swingup]``): the default
        pose of ``x0`` and of the ``[device]`` table's zeroing."""
        return self.swingup is None and self.loop.start == "upright"

    @property
    def x_ref(self) -> np.ndarray:
        """The balancing set-point state (2 N + 2,): the cart at ``setpoint``, upright, at rest."""
        out = np.zeros(2 * self.params.n_links + 2)
        out[0] = self.setpoint
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> HilScenario:
        """The scenario of a parsed TOML table (see the module docstring)."""
        data = dict(data)
        unknown = sorted(set(data) - set(FILE_KEYS))
        if unknown:
            raise ConfigError(
                f"unknown hardware scenario key(s) {', '.join(unknown)}; known: {', '.join(FILE_KEYS)}"
            )
        out: dict[str, Any] = {
            k: data[k] for k in ("name", "x0", "setpoint", "controller", "swingup") if k in data
        }
        if "params" in data:
            out["params"] = _in_table("params", Params.from_dict, data["params"])
        n_links = out["params"].n_links if "params" in out else Params().n_links
        if "rig" in data:
            out["rig"] = _in_table("rig", rig_from_dict, data["rig"])
        if "emulator" in data:
            out["emulator"] = _in_table("emulator", EmulatorConfig.from_dict, data["emulator"])
        if "hil" in data:
            out["loop"] = _in_table("hil", _table, LoopConfig, data["hil"], "hil")
        if "limits" in data:
            out["limits"] = _in_table("limits", _table, Limits, data["limits"], "limits")
        if "device" in data:
            upright = "swingup" not in data and out.get("loop", LoopConfig()).start == "upright"
            device = data["device"]
            if isinstance(device, dict):
                device = {"pose": "upright" if upright else "hanging", **device}
            out["device"] = _in_table("device", DeviceConfig.from_dict, device, n_links)
        if "x0" in out:
            out["x0"] = tuple(out["x0"])
        return cls(**out)

    @classmethod
    def from_toml(cls, path: str | Path | None, changes: dict[str, Any] | None = None) -> HilScenario:
        """The scenario of the file at ``path`` (None: the defaults) with ``changes`` applied
        (top-level keys and tables; those of :data:`MERGED_TABLES` updated key by key); an
        error names the file."""
        data = {} if path is None else read_toml(path, "hardware scenario")
        for key, value in (changes or {}).items():
            if key in MERGED_TABLES and isinstance(data.get(key), dict):
                value = {**data[key], **value}
            data[key] = value
        try:
            return cls.from_dict(data)
        except ConfigError as exc:
            if path is None:
                raise
            raise ConfigError(f"{path}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario as TOML-ready tables (rerunning its file gives the same run)."""
        emulator = dataclasses.asdict(self.emulator)
        emulator["faults"] = {k: v for k, v in emulator["faults"].items() if v is not None}
        out = {
            "name": self.name,
            "x0": list(self.x0),
            "setpoint": self.setpoint,
            "params": self.params.to_dict(),
            "rig": self.rig.to_dict(),
            "device": self.device.to_dict(),
            "emulator": {k: v for k, v in emulator.items() if v is not None},
            "hil": dataclasses.asdict(self.loop),
            "limits": dataclasses.asdict(self.limits),
            "controller": self.controller,
        }
        if self.swingup is not None:
            out["swingup"] = self.swingup
        return out
