"""The device contract and the ``[device]`` table: raw encoder counts and drive units to SI.

A rig's board reports raw encoder counts of the cart and the links and takes a command in its
drive's unit (a current, a voltage, a PWM duty). :class:`DeviceConfig` holds the conversions of
a scenario file's ``[device]`` table, and :class:`Device` is the one contract a real driver and
the emulator's client (:class:`dipcontrol.hardware.remote.RemoteDevice`) satisfy.

The conversion of channel ``i`` (0 the cart, 1.. the links), with ``c`` the raw count::

    y_i = sign_i (c_i - offset_i) / scale_i + reference_i

with ``scale`` the counts per metre (cart) or per radian (links, ``counts_per_rev / 2 pi``) and
``reference`` the pose at which the offsets were taken: the cart at 0 and the links hanging
(``pi``, the default, since zeroing happens on arming with the links hanging at rest) or
upright (0). The force on the cart and the drive's command are ``u = newton_per_command *
command``; a current drive through a motor constant ``Kt`` (N m / A) and a pulley of radius
``r`` (m) has ``newton_per_command = Kt / r``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from types import TracebackType
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from dipcontrol import validation as check
from dipcontrol.errors import ConfigError

ARMED = 0x01
"""Status flag: the drive is armed (it applies commands)."""
WATCHDOG = 0x02
"""Status flag: the command watchdog fired; latched until a disarm (stop) command."""
LOCKSTEP = 0x04
"""Status flag: the device steps on a simulated clock, one period per read (the emulator)."""
SATURATED = 0x08
"""Status flag: the last command was clipped to the drive's limit."""
FLAG_NAMES = {ARMED: "armed", WATCHDOG: "watchdog", LOCKSTEP: "lockstep", SATURATED: "saturated"}
"""The status flags by bit."""

POSES = {"hanging": math.pi, "upright": 0.0}
"""Reference poses of the links' zero offsets: the link angle (rad) at which they are taken."""


def flag_names(flags: int) -> list[str]:
    """The names of the status bits set in ``flags``."""
    return [name for bit, name in FLAG_NAMES.items() if flags & bit]


class Reading(NamedTuple):
    """One sample of the device: its time (s), the raw counts (n_channels,), its status flags
    and the command its drive applies (drive units)."""

    t_device: float
    counts: np.ndarray
    flags: int
    applied: float = 0.0


@dataclass(frozen=True)
class DeviceConfig:
    """The ``[device]`` table: counts and drive units to SI (see the module docstring).

    Parameters
    ----------
    counts_per_rev : int
        Link encoder counts per revolution, > 0; default 4096.
    counts_per_metre : float
        Cart encoder counts per metre, > 0; default 10000 (0.1 mm per count).
    zero_offsets : tuple of int
        Raw counts (cart, link 1, ..., link N) at the reference pose; default zeros. With
        ``zero_on_arm`` they are measured at arming instead. Its length (and that of
        ``signs``) is the channel count, N + 1; :meth:`from_dict` sizes both to the plant.
    zero_on_arm : bool
        Take the offsets from the first reading after arming (the rig at rest in the reference
        pose, the cart at the track's centre); default True.
    pose : {"hanging", "upright"}
        The links' reference pose of the offsets; default "hanging".
    signs : tuple of int
        +1 or -1 per channel: the encoder's direction against the package's convention.
    newton_per_command : float
        Force on the cart per drive unit (N per unit), != 0; default 1 (the command is the force).
    command_limit : float
        The drive's largest command magnitude (drive units), > 0; default 20.
    """

    counts_per_rev: int = 4096
    counts_per_metre: float = 10000.0
    zero_offsets: tuple[int, ...] = (0, 0, 0)
    zero_on_arm: bool = True
    pose: str = "hanging"
    signs: tuple[int, ...] = (1, 1, 1)
    newton_per_command: float = 1.0
    command_limit: float = 20.0

    def __post_init__(self) -> None:
        if not (isinstance(self.counts_per_rev, int) and self.counts_per_rev > 0):
            raise ConfigError(
                f"device counts_per_rev must be a whole number > 0, got {self.counts_per_rev!r}"
            )
        check.positive("device counts_per_metre", self.counts_per_metre, unit="counts/m")
        check.positive("device command_limit", self.command_limit, unit="drive units")
        if not (check.is_number(self.newton_per_command) and self.newton_per_command != 0):
            raise ConfigError(
                f"device newton_per_command must be a number != 0, got {self.newton_per_command!r}"
            )
        if self.pose not in POSES:
            raise ConfigError(f"device pose must be one of {', '.join(POSES)}, got {self.pose!r}")
        if not isinstance(self.zero_on_arm, bool):
            raise ConfigError(f"device zero_on_arm must be true or false, got {self.zero_on_arm!r}")
        offsets, signs = tuple(self.zero_offsets), tuple(self.signs)
        if len(offsets) != len(signs) or len(offsets) < 2:
            raise ConfigError(
                f"device zero_offsets and signs need one entry per channel (cart, links), "
                f"got {len(offsets)} and {len(signs)}"
            )
        if not all(isinstance(v, int) for v in offsets):
            raise ConfigError(f"device zero_offsets must be whole counts, got {list(offsets)}")
        if not all(v in (1, -1) for v in signs):
            raise ConfigError(f"device signs must be +1 or -1, got {list(signs)}")
        object.__setattr__(self, "zero_offsets", offsets)
        object.__setattr__(self, "signs", signs)

    @property
    def n_channels(self) -> int:
        """Encoder channels: the cart and each link."""
        return len(self.signs)

    @property
    def scale(self) -> np.ndarray:
        """Counts per SI unit of each channel (n_channels,): per metre, then per radian."""
        return np.array(
            [self.counts_per_metre] + [self.counts_per_rev / (2 * math.pi)] * (self.n_channels - 1)
        )

    @property
    def reference(self) -> np.ndarray:
        """The reference pose of the offsets (n_channels,): cart 0 m, links at ``pose`` (rad)."""
        return np.array([0.0] + [POSES[self.pose]] * (self.n_channels - 1))

    def measurement(self, counts: Any, offsets: Any = None) -> np.ndarray:
        """``y = [x, theta1, ..., thetaN]`` (m, rad) of raw ``counts`` (n_channels,); ``offsets``
        default the table's."""
        offsets = np.asarray(self.zero_offsets if offsets is None else offsets, dtype=float)
        return (
            np.asarray(self.signs) * (np.asarray(counts, dtype=float) - offsets) / self.scale + self.reference
        )

    def counts(self, y: Any, offsets: Any = None) -> np.ndarray:
        """The raw counts (n_channels,) int64 of ``y`` (m, rad), rounded: the inverse of
        :meth:`measurement` (an encoder's quantisation)."""
        offsets = np.asarray(self.zero_offsets if offsets is None else offsets, dtype=float)
        raw = np.asarray(self.signs) * (np.asarray(y, dtype=float) - self.reference) * self.scale + offsets
        return np.round(raw).astype(np.int64)

    def command(self, force: float) -> float:
        """The drive's command (drive units) for ``force`` (N), clipped to ``command_limit``."""
        return float(np.clip(force / self.newton_per_command, -self.command_limit, self.command_limit))

    def force(self, command: float) -> float:
        """The force (N) of a drive ``command``."""
        return float(command) * self.newton_per_command

    @classmethod
    def for_links(cls, n_links: int, **fields: Any) -> DeviceConfig:
        """The table of a rig of ``n_links`` links: ``zero_offsets`` and ``signs`` not given are
        zeros and ones, one per channel (the cart and each link)."""
        fields.setdefault("zero_offsets", (0,) * (n_links + 1))
        fields.setdefault("signs", (1,) * (n_links + 1))
        return cls(**fields)

    @classmethod
    def from_dict(cls, data: Any, n_links: int = 2) -> DeviceConfig:
        """The ``[device]`` table as a DeviceConfig of ``n_links`` links (unknown keys, or
        ``zero_offsets`` / ``signs`` of another length than N + 1, are errors)."""
        if not isinstance(data, dict):
            raise ConfigError("device must be a table (the [device] conversions)")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(
                f"unknown device key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
            )
        data = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
        table = cls.for_links(n_links, **data)
        table.require_links(n_links)
        return table

    def require_links(self, n_links: int) -> None:
        """One-line ConfigError unless the table has a channel per link and the cart."""
        if self.n_channels != n_links + 1:
            raise ConfigError(
                f"the [device] table has {self.n_channels} channels but the plant has {n_links} "
                f"link(s): give zero_offsets and signs {n_links + 1} entries each (cart, links)"
            )

    def to_dict(self) -> dict[str, Any]:
        """The table as a dict (TOML-ready)."""
        return {
            f.name: (list(v) if isinstance(v, tuple) else v)
            for f, v in zip(dataclasses.fields(self), dataclasses.astuple(self), strict=True)
        }


@runtime_checkable
class Device(Protocol):
    """A rig's board: read raw counts, write drive commands, arm and disarm.

    A context manager: ``with device:`` opens it and, on the way out, commands zero, disarms
    and closes it, whatever ended the block.

    Members: ``open()`` / ``close()``; ``read() -> Reading | None`` (None when no valid reading
    arrived within ``timeout`` seconds, which the loop sets from its period); ``write(command)``
    in the drive's unit; ``arm()`` / ``disarm()`` (each True when the device acknowledged);
    ``status`` (the last reported flags); ``n_channels`` (the encoder channels the board
    declared when it was opened, None if it declares none); ``lockstep`` (whether the device
    runs on a simulated clock) and ``period`` (its lock-step period, s); ``rejected`` (frames
    or readings refused, by reason) and ``hello()`` (the device's configuration and counters,
    None if it is silent).
    """

    timeout: float

    @property
    def status(self) -> int:
        """The last status flags the device reported."""
        ...

    @property
    def n_channels(self) -> int | None:
        """The encoder channels the board declared on opening (the cart and each link)."""
        ...

    @property
    def lockstep(self) -> bool:
        """Whether the device steps on a simulated clock (one period per read)."""
        ...

    @property
    def period(self) -> float | None:
        """The lock-step period (s), None in real time."""
        ...

    @property
    def rejected(self) -> dict[str, int]:
        """Frames or readings refused, by reason."""
        ...

    def hello(self, timeout: float = 0.2) -> dict[str, int] | None:
        """The device's configuration and counters, or None when it does not answer."""
        ...

    def open(self) -> None: ...

    def close(self) -> None: ...

    def read(self) -> Reading | None: ...

    def write(self, command: float) -> None: ...

    def arm(self) -> bool: ...

    def disarm(self) -> bool: ...

    def __enter__(self) -> Device: ...

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None: ...
