"""The emulated rig: the nonlinear plant behind a board's encoders and drive, stepped in fixed sub-steps.

:class:`Emulator` is the device side of :mod:`dipcontrol.hardware.protocol` without the
transport (:mod:`dipcontrol.hardware.server` serves it). It integrates the plant of any number
of links N (:func:`~dipcontrol.model.plant.plant_for`: the generated double, the closed-form
chain otherwise) with :func:`~dipcontrol.model.integration.rk4_step` in fixed sub-steps
``substep``, on N + 1 encoder channels (the cart, then the links), and models:

- the encoders: the state's positions with the rig's Gaussian noise (``[rig] noise_std``),
  turned into raw counts by the ``[device]`` table (its quantisation) with the emulator's own raw
  offsets (``raw_offsets``: what the counts read at the reference pose before any zeroing);
- the drive: a command (drive units) clipped to the table's ``command_limit`` (the actuator's
  limit), applied ``[rig] delay`` seconds after it arrives, through a first-order lag
  ``tau df/dt = u - f`` (``[rig] actuator_tau``);
- end stops at ``|x| = track``, new physics stated here: a stiff one-sided spring-damper on the
  cart, ``F = -k (x - track) - c xdot`` beyond ``+track`` (mirrored at ``-track``), while the
  cart is inside the stop, ``k = stop_stiffness`` (N/m), ``c = stop_damping`` (N s/m). With
  the defaults (2e4 N/m, 150 N s/m) the stop's period is ~50 ms on a 1.5 kg cart, resolved by
  the 0.5 ms sub-steps (RK4 is stable to ``h omega < 2.8``);
- a command watchdog (moteus's ``servo.default_timeout_s``): armed and no command for
  ``watchdog`` seconds, the drive zeroes its force, disarms and latches ``WATCHDOG``; only a
  disarm (stop) clears it, and arming is refused while it is latched;
- a hand that holds the links (``hold``, default on): until the drive is armed and takes its
  first command, the plant stays at its start pose ``x0`` at rest (zero velocity), as a rig's
  owner holds it while the loop starts; then it lets go. ``hold = false``: the plant moves
  from the emulator's start;
- the board's 32-bit encoder counters, which wrap around (``raw_offsets`` near ``2**31``
  shows it) and start over at zero when the board reboots;
- fault injection on the device's side (:class:`Faults`): pushing the links (a step in the link
  velocities), freezing a sensor channel, a jump of the counts, a STATE whose applied command
  is NaN, rebooting (the board's clock, arming and counters start over while the plant keeps
  moving); the frame faults are the server's.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dipcontrol import validation as check
from dipcontrol.errors import ConfigError
from dipcontrol.hardware.device import ARMED, LOCKSTEP, SATURATED, WATCHDOG, DeviceConfig
from dipcontrol.model.integration import rk4_step
from dipcontrol.model.params import Params
from dipcontrol.model.plant import plant_for
from dipcontrol.sim.rig import RigEffects, sensor_noise


def default_rig(n_links: int = 2) -> RigEffects:
    """The emulator's default rig effects for ``n_links`` links: sensor noise 5e-5 m on x and
    5e-4 rad on each angle, and a 2 ms actuator lag (the quantisation is the ``[device]`` table's
    counts)."""
    return RigEffects(noise_std=(5e-5,) + (5e-4,) * n_links, actuator_tau=0.002, delay=0.0)


DEFAULT_RIG = default_rig(2)
"""The double's default rig effects (:func:`default_rig`): noise on x, theta1, theta2 (m, rad,
rad) and a 2 ms actuator lag."""


def hanging(n_links: int = 2) -> tuple[float, ...]:
    """The hanging rest state (2 N + 2,): the cart at 0, every link at pi, at rest."""
    return (0.0, 0.0) + (math.pi, 0.0) * n_links


@dataclass(frozen=True)
class Faults:
    """Faults to inject (``[emulator.faults]``; at times of the board's clock, s).

    Parameters
    ----------
    drop, duplicate, reorder, corrupt : float
        Probability per reply of dropping it, sending it twice, holding it back until after the
        next one, flipping one of its bytes; default 0.
    reply_delay : float
        Delay of every reply (s), real time only; default 0.
    silent_at : float, optional
        From this time on the board stops answering.
    freeze_at, freeze_channel : float, int
        From ``freeze_at`` on, channel ``freeze_channel`` (0 cart, 1.. links) keeps its count.
    push_at, push : float, tuple of float
        At ``push_at`` the link velocities jump by ``push`` (rad/s per link, repeated or cut
        to the plant's N links).
    reboot_at : float, optional
        At this time the board reboots: its clock restarts at 0, it is disarmed, the command is
        0, its counters start over at zero.
    jump_at, jump : float, tuple of int
        From ``jump_at`` on, the counts read ``jump`` more (counts per channel: cart, links), as
        a slipped encoder or a glitch.
    nan_at : float, optional
        From this time on the STATE's applied command reads NaN.
    seed : int
        Seed of the fault draws; default 0.
    """

    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    corrupt: float = 0.0
    reply_delay: float = 0.0
    silent_at: float | None = None
    freeze_at: float | None = None
    freeze_channel: int = 1
    push_at: float | None = None
    push: tuple[float, ...] = (0.0, 0.0)
    reboot_at: float | None = None
    jump_at: float | None = None
    jump: tuple[int, ...] = (0,)
    nan_at: float | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop", "duplicate", "reorder", "corrupt"):
            value = getattr(self, name)
            if not (check.is_number(value) and 0 <= value <= 1):
                raise ConfigError(f"fault {name} must be a probability in [0, 1], got {value!r}")
        check.positive("fault reply_delay", self.reply_delay, allow_zero=True, unit="s")
        for name in ("silent_at", "freeze_at", "push_at", "reboot_at", "jump_at", "nan_at"):
            check.positive(f"fault {name}", getattr(self, name), allow_zero=True, allow_none=True, unit="s")
        object.__setattr__(self, "push", tuple(float(v) for v in np.atleast_1d(self.push)))
        object.__setattr__(self, "jump", tuple(int(v) for v in np.atleast_1d(self.jump)))

    @property
    def frame_faults(self) -> bool:
        """Whether any reply is dropped, duplicated, reordered, corrupted or delayed."""
        return any((self.drop, self.duplicate, self.reorder, self.corrupt, self.reply_delay))


@dataclass(frozen=True)
class EmulatorConfig:
    """The ``[emulator]`` table (SI units; see the module docstring).

    Parameters
    ----------
    substep : float
        Fixed integration step (s), > 0; default 0.5 ms.
    watchdog : float
        Command timeout of the drive (s), > 0; default 20 ms.
    track : float
        Half-length of the track, where the end stops begin (m), > 0; default 0.6.
    stop_stiffness, stop_damping : float
        The end stops' spring (N/m) and damper (N s/m); defaults 2e4 and 150.
    raw_offsets : tuple of int, optional
        Raw counts at the reference pose; default the ``[device]`` table's ``zero_offsets``.
    lockstep : bool
        Step one ``period`` per read on a simulated clock instead of the wall clock.
    period : float
        The lock-step period (s), > 0; default 2 ms.
    hold : bool
        Hold the plant at its start pose, at rest, until the drive is armed and takes its first
        command; default True (False: it moves from the start).
    faults : Faults
        Faults to inject; default none.
    """

    substep: float = 0.0005
    watchdog: float = 0.02
    track: float = 0.6
    stop_stiffness: float = 2.0e4
    stop_damping: float = 150.0
    raw_offsets: tuple[int, ...] | None = None
    lockstep: bool = False
    period: float = 0.002
    hold: bool = True
    faults: Faults = field(default_factory=Faults)

    def __post_init__(self) -> None:
        for name, unit in (("substep", "s"), ("watchdog", "s"), ("track", "m"), ("period", "s")):
            check.positive(f"emulator {name}", getattr(self, name), unit=unit)
        check.positive("emulator stop_stiffness", self.stop_stiffness, unit="N/m")
        check.positive("emulator stop_damping", self.stop_damping, allow_zero=True, unit="N s/m")
        if self.raw_offsets is not None:
            object.__setattr__(self, "raw_offsets", tuple(int(v) for v in self.raw_offsets))
        for name in ("lockstep", "hold"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"emulator {name} must be true or false, got {getattr(self, name)!r}")

    @classmethod
    def from_dict(cls, data: Any) -> EmulatorConfig:
        """The ``[emulator]`` table (with its ``[emulator.faults]``); unknown keys are errors."""
        if not isinstance(data, dict):
            raise ConfigError("emulator must be a table")
        data = dict(data)
        faults = data.pop("faults", {})
        for table, klass, where in ((data, cls, "emulator"), (faults, Faults, "emulator.faults")):
            known = {f.name for f in dataclasses.fields(klass)} - {"faults"}
            unknown = sorted(set(table) - known)
            if unknown:
                raise ConfigError(
                    f"unknown {where} key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
                )
        faults = {k: tuple(v) if isinstance(v, list) else v for k, v in faults.items()}
        return cls(**data, faults=Faults(**faults))


class Emulator:
    """The emulated board and plant (see the module docstring).

    Parameters
    ----------
    params : the plant, N links
    device : the ``[device]`` table (counts and drive units), N + 1 channels
    config : the ``[emulator]`` table
    rig : noise, delay and actuator lag (``sample_time`` and encoder fields are not used: the
        loop sets the rate, the table the counts); default :func:`default_rig` of N
    x0 : the initial state (2 N + 2,); default hanging at rest
    """

    def __init__(
        self,
        params: Params,
        device: DeviceConfig,
        config: EmulatorConfig | None = None,
        rig: RigEffects | None = None,
        x0: Any = None,
    ) -> None:
        self.plant = plant_for(params)
        self.n_links = params.n_links
        device.require_links(self.n_links)
        self.device = device
        self.config = config or EmulatorConfig()
        self.rig = default_rig(self.n_links) if rig is None else rig
        if self.rig.counts_per_rev is not None or self.rig.cart_resolution is not None:
            raise ConfigError(
                "the emulator's quantisation is the [device] table's counts; drop them from [rig]"
            )
        if self.rig.actuator_effects:
            raise ConfigError(
                "the emulator applies noise, delay and actuator lag; drop force_noise_std, "
                "response and pushes from [rig]"
            )
        n = device.n_channels
        if self.rig.noise_std is not None and len(self.rig.noise_std) != n:
            raise ConfigError(
                f"rig noise_std has {len(self.rig.noise_std)} entries but the rig has {n} encoders "
                "(x, then an angle per link)"
            )
        self.offsets = np.asarray(self.config.raw_offsets or device.zero_offsets, dtype=float)
        if self.offsets.shape != (n,):
            raise ConfigError(f"emulator raw_offsets need {n} entries (cart, links), got {self.offsets.size}")
        self.x = check.state("x0", hanging(self.n_links) if x0 is None else x0, 2 * n)  # (2N+2,)
        self.held = self.config.hold  # the hand holds the links at x0 until the first command
        if self.held:
            self.x[1::2] = 0.0
        self.f = 0.0  # the force the actuator applies (N)
        self.t = 0.0  # simulated time since start (s)
        self.t_boot = 0.0  # simulated time of the last (re)boot: the board's clock is t - t_boot
        self.rng = np.random.default_rng(self.rig.seed)
        self.faults = self.config.faults
        self._pending: deque[tuple[float, float]] = deque()  # (time to apply, force N) in flight
        self.u = 0.0  # the force the drive is commanded (after the delay), N
        self.command_value = 0.0  # the last accepted command (drive units)
        self.saturated = False
        self.armed = False
        self.watchdog_latched = False
        self.t_command = 0.0
        self.t_trip = 0.0
        self.commands = 0
        self.watchdog_trips = 0
        self.refused = 0
        self._frozen: np.ndarray | None = None
        self._done: set[str] = set()

    # ------------------------------------------------------------------ the board's clock
    @property
    def clock(self) -> float:
        """The board's time (s): since the last (re)boot."""
        return self.t - self.t_boot

    @property
    def flags(self) -> int:
        """The status flags of the board."""
        return (
            (ARMED if self.armed else 0)
            | (WATCHDOG if self.watchdog_latched else 0)
            | (LOCKSTEP if self.config.lockstep else 0)
            | (SATURATED if self.saturated else 0)
        )

    def arm(self, at: float | None = None) -> None:
        """Arm the drive (refused while the watchdog is latched) at simulated time ``at`` (s,
        default ``t``); the watchdog counts from then."""
        if not self.watchdog_latched:
            self.armed = True
            self.t_command = (self.t if at is None else max(at, self.t)) - self.t_boot

    def disarm(self) -> None:
        """Zero, disarm and clear a latched watchdog (the stop command)."""
        self._zero()
        self.armed = False
        self.watchdog_latched = False

    def command(self, value: float, at: float | None = None) -> bool:
        """Accept a command (drive units) when armed, arrived at simulated time ``at`` (s;
        default now, ``t``; later in real time when the plant is still catching up); True if
        accepted. It acts ``delay`` after it arrived and feeds the watchdog from then."""
        if not (self.armed and math.isfinite(value)):
            self.refused += 1
            return False
        at = self.t if at is None else max(at, self.t)
        limit = self.device.command_limit
        self.saturated = abs(value) > limit
        self.command_value = float(np.clip(value, -limit, limit))
        self._pending.append((at + self.rig.delay, self.device.force(self.command_value)))
        self.t_command = at - self.t_boot
        self.commands += 1
        self.held = False  # the loop has the rig: the hand lets go
        return True

    def sample(self) -> tuple[int, float, list[int]]:
        """``(flags, applied command, counts)`` of the encoders now (noise, then quantisation)."""
        y = self.x[0::2].copy()
        if self.rig.noise_std is not None:
            y += sensor_noise(self.rng, self.rig.noise_std)
        counts = self.device.counts(y, self.offsets)
        if self._frozen is not None:
            counts[self.faults.freeze_channel] = self._frozen[self.faults.freeze_channel]
        elif self._due("freeze_at"):
            self._frozen = counts.copy()
        f = self.faults
        if f.jump_at is not None and self.t >= f.jump_at:
            counts = counts + np.resize(np.asarray(f.jump, dtype=np.int64), counts.size)
        applied = math.nan if f.nan_at is not None and self.t >= f.nan_at else self.command_value
        half = 1 << 31  # the board's 32-bit counters wrap around
        return self.flags, applied, [int((c + half) % (1 << 32) - half) for c in counts]

    # ------------------------------------------------------------------ the physics
    def end_stop_force(self, x: np.ndarray) -> float:
        """The end stops' force on the cart (N) at state ``x`` (see the module docstring)."""
        over = abs(x[0]) - self.config.track
        if over <= 0:
            return 0.0
        side = math.copysign(1.0, x[0])
        return -side * self.config.stop_stiffness * over - self.config.stop_damping * x[1]

    def _rhs(self, t: float, z: np.ndarray) -> np.ndarray:
        out = np.empty(z.size)  # the plant's 2 N + 2 states and the actuator's force
        tau = self.rig.actuator_tau
        applied = z[-1] if tau > 0 else self.u
        out[:-1] = self.plant.dynamics(z[:-1], applied + self.end_stop_force(z))
        out[-1] = (self.u - z[-1]) / tau if tau > 0 else 0.0
        return out

    def advance(self, t_end: float) -> int:
        """Integrate in whole sub-steps up to ``t_end`` (s of simulated time); the count taken."""
        h = self.config.substep
        steps = 0
        while self.t + h <= t_end + 1e-12:
            self._events()
            if not self.held:  # held: the links stay at the start pose, at rest
                z = rk4_step(self._rhs, self.t, np.append(self.x, self.f), h)
                self.x, self.f = z[:-1], float(z[-1]) if self.rig.actuator_tau > 0 else self.u
            self.t += h
            steps += 1
        self._events()
        return steps

    def _events(self) -> None:
        """What happens at a sub-step's start: commands arriving, the watchdog, scheduled faults."""
        while self._pending and self._pending[0][0] <= self.t + 1e-12:
            self.u = self._pending.popleft()[1]
        if self.armed and self.clock - self.t_command > self.config.watchdog:
            self._zero()
            self.armed = False
            self.watchdog_latched = True
            self.watchdog_trips += 1
            self.t_trip = self.clock
        if self._due("push_at"):
            self.x[3::2] += np.resize(self.faults.push, self.n_links)
        if self._due("reboot_at"):
            self.t_boot = self.t
            self.armed = self.watchdog_latched = False
            self.t_command = self.t_trip = 0.0
            self.commands = self.watchdog_trips = 0
            self.offsets = self.offsets - self.device.counts(self.x[0::2], self.offsets)  # read 0 now
            self._zero()

    def _due(self, name: str) -> bool:
        """Whether the scheduled fault ``name`` is due now (once each; the reboot's on the run's clock)."""
        at = getattr(self.faults, name)
        if at is None or name in self._done or self.t < at:
            return False
        self._done.add(name)
        return True

    def _zero(self) -> None:
        self._pending.clear()
        self.u = 0.0
        self.command_value = 0.0
        self.saturated = False

    def set_faults(self, faults: Faults) -> None:
        """Replace the injected faults (the scheduled ones fire again when due)."""
        self.faults = faults
        self._done.clear()
        self._frozen = None

    def info(self) -> dict[str, int]:
        """The counters of the INFO frame (without the server's receive counters)."""
        return {
            "n_channels": self.device.n_channels,
            "lockstep": int(self.config.lockstep),
            "period_us": round(self.config.period * 1e6),
            "watchdog_us": round(self.config.watchdog * 1e6),
            "commands": self.commands,
            "watchdog_trips": self.watchdog_trips,
            "t_trip_us": round(self.t_trip * 1e6),
            "t_command_us": round(self.t_command * 1e6),
        }
