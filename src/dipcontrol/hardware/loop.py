"""The hardware loop: a fixed-rate control loop with a state machine, latched limits and a timing log.

:class:`HilLoop` runs a controller of the contract (:mod:`dipcontrol.control.contract`) on a
:class:`~dipcontrol.hardware.device.Device`:

- **timing**: absolute deadlines ``t0 + k / rate``; it sleeps until ``spin`` seconds before a
  deadline, then spins on ``time.perf_counter`` (sleep-then-spin). Per step it records the
  **jitter** (wake-up minus deadline), the **latency** (from sending the read request to sending
  the command), the controller's and estimator's **compute** time and whether the step
  **overran** (its work ended after the next deadline). More than a whole period behind, it
  skips to the next deadline and counts the skipped ones. The garbage collector is paused
  during the loop (a collection would be a multi-millisecond stall). A lock-step device (the
  emulator's simulated clock) is run without waiting: the time is ``k / rate``.
- **the state machine** ``disabled -> armed -> waiting -> running -> fault | stopped``; every
  transition is logged with its cause. Arming zeroes the encoders (the mean of
  ``zero_samples`` readings, the rig at rest in the ``[device]`` pose) unless the table gives
  the offsets. Waiting holds zero force until the start condition holds (``start``: "upright",
  "hanging" or "now").
- **any number of links** N: the ``[device]`` table's N + 1 channels (the cart, then the
  links) give ``y = [x, theta1, ..., thetaN]`` and the state ``[x, xdot, theta1, theta1dot,
  ...]`` (2 N + 2); the limits and the start condition look at every link. A device whose HELLO
  declares another channel count is refused before arming.
- **limits** (:class:`Limits`) that latch a fault: the cart near the end stops, a link speed,
  the demanded force, a stale reading (no valid one within ``stale_periods`` periods of the last),
  a device that reports itself disarmed or its watchdog fired (it rebooted, or timed out).
  Rejected frames (duplicated, out of order, corrupted) are counted and never acted on: a step
  without a valid reading sends no command (the drive holds the last one).
- **readings checked in full**: a value that is not finite (the device time, the applied
  command, a count) latches a fault naming the field; the encoders are the board's 32-bit
  counters, unwrapped across their wrap-around, and a count that moves more than
  ``speed_limit`` times the time since the last reading (in the channel's counts, the cart's in
  m/s) latches an encoder-jump fault; a board whose clock went back has rebooted (a fault,
  never resumed).
- **the way out**: whatever ends the run (a fault, the end, a signal, an exception), a ``finally``
  commands zero and disarms the device (the device's watchdog covers a killed process). With a
  :class:`~dipcontrol.interrupts.SignalGuard`, a signal before arming raises before
  anything is sent, the first one after arming stops the run, and later ones cannot interrupt
  the safe stop.
- **what is missing**: while waiting for the start condition, ``notify`` is told once a second
  what is missing ("link 1 is 172 deg from upright: lift it"), and every transition.
- **estimation**: an output-feedback controller's filter (Kalman, EKF) runs on every reading
  at the loop's period; a state feedback gets the measured positions and velocities from
  differences over the device's clock, low-passed with time constant ``velocity_tau``
  (:func:`~dipcontrol.sim.rig.velocity_estimate`, the simulator's and the batch kernel's too).
- **rates**: a controller with its own period ``k / rate`` (an NMPC) is called every k-th step
  and its force held between (its solve inside that step: a solve longer than the period
  overruns, and the timing log shows it); a continuous law is called every step.
"""

from __future__ import annotations

import gc
import math
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dipcontrol import validation as check
from dipcontrol.analysis.benchmark import wrap_angle
from dipcontrol.control.contract import Controller, require_controller
from dipcontrol.errors import ConfigError
from dipcontrol.hardware.device import ARMED, WATCHDOG, Device, DeviceConfig, Reading, flag_names
from dipcontrol.hardware.readings import Encoders, LatchedFaultError, channel_name
from dipcontrol.interrupts import Interrupted, SignalGuard, signal_label
from dipcontrol.sim.rig import velocity_estimate

STATES = ("disabled", "armed", "waiting", "running", "fault", "stopped")
"""The loop's states, in the order a run passes them (it ends in fault or stopped)."""
STARTS = ("upright", "hanging", "now")
"""Start conditions of the waiting state."""


@dataclass(frozen=True)
class Limits:
    """Software limits that latch a fault (SI units).

    Parameters
    ----------
    x_limit : float
        Largest ``|x|`` (m) before the end stops; default 0.5.
    speed_limit : float
        Largest link speed ``|theta_i dot|`` (rad/s); default 40.
    u_max : float
        The force is clipped to ``|u| <= u_max`` (N); default 20.
    u_fault : float, optional
        A demanded ``|u|`` above it (or a non-finite one) latches a fault (N); default ``3 u_max``.
    stale_periods : float
        No valid reading within this many periods of the last latches a fault; default 3.
    """

    x_limit: float = 0.5
    speed_limit: float = 40.0
    u_max: float = 20.0
    u_fault: float | None = None
    stale_periods: float = 3.0

    def __post_init__(self) -> None:
        check.positive("x_limit", self.x_limit, unit="m")
        check.positive("speed_limit", self.speed_limit, unit="rad/s")
        check.positive("u_max", self.u_max, unit="N")
        check.positive("u_fault", self.u_fault, allow_none=True, unit="N")
        check.positive("stale_periods", self.stale_periods)
        if self.u_fault is None:
            object.__setattr__(self, "u_fault", 3.0 * self.u_max)


@dataclass(frozen=True)
class LoopConfig:
    """How the loop runs (SI units).

    Parameters
    ----------
    rate : float
        Loop rate (Hz), > 0; default 500.
    duration : float
        Time in the running state (s), > 0; default 10.
    start : {"upright", "hanging", "now"}
        The start condition: every link within ``start_angle`` of upright, or hanging and at
        rest (link speeds under 0.5 rad/s), or at once; default "upright".
    start_angle : float
        Angle tolerance of the start condition (rad); default 0.2.
    wait_timeout : float
        Longest wait for the start condition (s); default 10.
    spin : float
        Spin (busy-wait) this long before each deadline (s); default 0.5 ms.
    read_timeout : float
        How long a read waits for its answer, as a fraction of the period; default 0.5.
    lockstep_timeout : float
        How long a read of a lock-step device waits (s of wall time); default 1, generous so
        that a loaded machine's scheduling (two test suites on two cores) is not taken for a
        lost reply: on the simulated clock nothing is late, only lost.
    zero_samples : int
        Readings averaged to zero the encoders on arming; default 20.
    rest_tolerance : tuple of float
        Largest spread of the zeroing readings (m, rad): the rig must be at rest; default
        (0.005, 0.02).
    velocity_tau : float
        Low-pass time constant of the differenced velocities (s), >= 0 (0: plain backward
        differences, whose count quantisation a stiff LQR turns into a chattering force);
        default 0.01.
    """

    rate: float = 500.0
    duration: float = 10.0
    start: str = "upright"
    start_angle: float = 0.2
    wait_timeout: float = 10.0
    spin: float = 0.0005
    read_timeout: float = 0.5
    lockstep_timeout: float = 1.0
    zero_samples: int = 20
    rest_tolerance: tuple[float, float] = (0.005, 0.02)
    velocity_tau: float = 0.01

    def __post_init__(self) -> None:
        for name in ("rate", "duration", "start_angle", "wait_timeout", "read_timeout", "lockstep_timeout"):
            check.positive(name, getattr(self, name))
        check.positive("spin", self.spin, allow_zero=True, unit="s")
        check.positive("velocity_tau", self.velocity_tau, allow_zero=True, unit="s")
        check.count("zero_samples", self.zero_samples, minimum=1)
        if self.start not in STARTS:
            raise ConfigError(f"start must be one of {', '.join(STARTS)}, got {self.start!r}")

    @property
    def period(self) -> float:
        """The loop period (s)."""
        return 1.0 / self.rate


@dataclass
class HilRecord:
    """What a loop run recorded (arrays per step, ``n`` steps; times in s from the first deadline).

    ``t`` the deadline, ``t_device`` the reading's device time (NaN: none), ``y`` (n, N + 1)
    the measurement, ``x_hat`` (n, 2 N + 2) the estimate, ``u_demand`` the controller's force, ``u`` the
    force sent (N; NaN: no command that step), ``command`` the drive command sent, ``state``
    the index in :data:`STATES`, ``jitter``, ``latency``, ``compute`` (s) and ``overrun``;
    ``events`` the transitions ``(t, step, from, to, cause)``; ``rejected`` the rejected frames
    by reason; ``status`` (fault or stopped), ``message`` (its cause), ``t_event``, ``t_run``
    (the deadline the running state began, NaN if never), ``offsets`` the zero offsets used,
    ``skipped`` deadlines skipped after a stall, ``error`` an exception that ended the run.
    """

    t: np.ndarray
    t_device: np.ndarray
    y: np.ndarray
    x_hat: np.ndarray
    u_demand: np.ndarray
    u: np.ndarray
    command: np.ndarray
    state: np.ndarray
    jitter: np.ndarray
    latency: np.ndarray
    compute: np.ndarray
    overrun: np.ndarray
    events: list[tuple[float, int, str, str, str]] = field(default_factory=list)
    rejected: dict[str, int] = field(default_factory=dict)
    status: str = "stopped"
    message: str = ""
    t_event: float = float("nan")
    t_run: float = float("nan")
    offsets: list[int] = field(default_factory=list)
    skipped: int = 0
    lockstep: bool = False
    error: BaseException | None = None

    @property
    def n(self) -> int:
        """Steps recorded."""
        return int(self.t.size)

    def timing(self) -> dict[str, Any]:
        """Jitter, latency and compute percentiles (ms), overruns and skips, over the steps."""

        def stats(values: np.ndarray) -> dict[str, float | None]:
            v = values[np.isfinite(values)] * 1e3
            if v.size == 0:
                return {"p50_ms": None, "p99_ms": None, "max_ms": None}
            return {
                "p50_ms": float(np.percentile(v, 50)),
                "p99_ms": float(np.percentile(v, 99)),
                "max_ms": float(v.max()),
            }

        overruns = int(self.overrun.sum())
        return {
            "steps": self.n,
            "lockstep": self.lockstep,
            "jitter": stats(self.jitter),
            "latency": stats(self.latency),
            "compute": stats(self.compute),
            "overruns": overruns,
            "overruns_per_1000": 1000.0 * overruns / self.n if self.n else None,
            "skipped": self.skipped,
        }


class HilLoop:
    """The loop of one run (see the module docstring).

    Parameters
    ----------
    device : an open :class:`~dipcontrol.hardware.device.Device`
    table : the ``[device]`` conversions
    controller : a controller of the contract, built (and compiled) before the loop
    limits, config : the safety limits and the loop's settings
    interrupts : the signal guard of the process (see the module docstring); default none
    notify : called with each transition's and each waiting hint's line; default none
    """

    def __init__(
        self,
        device: Device,
        table: DeviceConfig,
        controller: Controller,
        limits: Limits | None = None,
        config: LoopConfig | None = None,
        interrupts: SignalGuard | None = None,
        notify: Callable[[str], None] | None = None,
    ) -> None:
        if not isinstance(device, Device):
            raise ConfigError(
                f"device {type(device).__name__} does not follow the device contract "
                "(dipcontrol.hardware.device.Device)"
            )
        self.device = device
        self.table = table
        self.controller = require_controller(controller)
        self.limits = limits or Limits()
        self.config = config or LoopConfig()
        P = self.config.period
        own = self.controller.sample_time
        self.every = 1 if own is None else round(own / P)
        if own is not None and (self.every < 1 or abs(self.every * P - own) > 1e-9 * own):
            raise ConfigError(
                f"the controller runs at {own} s, not a whole number of loop periods ({P} s); "
                f"choose a rate with {own} s a multiple of its period"
            )
        est = self.controller.estimator
        if est is not None and (est.sample_time is None or abs(est.sample_time - P) > 1e-9 * P):
            raise ConfigError(
                f"the estimator runs at {est.sample_time} s but the loop at {P} s; "
                "design it for the loop's period (--rate)"
            )
        if device.n_channels is not None and device.n_channels != table.n_channels:
            raise ConfigError(
                f"the device declares {device.n_channels} encoder channels but the [device] table "
                f"has {table.n_channels} (the cart and {table.n_channels - 1} link(s)); "
                "check the board and the scenario's [params]"
            )
        if device.lockstep and abs(device.period - P) > 1e-9:
            raise ConfigError(
                f"the device steps {device.period} s per read in lock-step but the loop's period "
                f"is {P} s; run at --rate {1 / device.period:g}"
            )
        self.state = "disabled"
        self.interrupts = interrupts
        self.notify = notify or (lambda line: None)
        self._record: HilRecord | None = None

    # ------------------------------------------------------------------ public
    def run(self) -> HilRecord:
        """Arm, zero, wait, run and stop (see the module docstring); the record of the run."""
        cfg, P = self.config, self.config.period
        n_max = math.ceil((cfg.wait_timeout + cfg.duration) / P) + cfg.zero_samples + 10
        nan = np.full(n_max, np.nan)
        n_ch = self.table.n_channels
        rec = HilRecord(
            t=nan.copy(),
            t_device=nan.copy(),
            y=np.full((n_max, n_ch), np.nan),
            x_hat=np.full((n_max, 2 * n_ch), np.nan),
            u_demand=nan.copy(),
            u=nan.copy(),
            command=nan.copy(),
            state=np.zeros(n_max, dtype=np.int8),
            jitter=nan.copy(),
            latency=nan.copy(),
            compute=nan.copy(),
            overrun=np.zeros(n_max, dtype=bool),
            lockstep=bool(self.device.lockstep),
        )
        self._record = rec
        self.device.timeout = cfg.lockstep_timeout if self.device.lockstep else cfg.read_timeout * P
        self._k = self._n = 0  # the current step, the rows recorded
        self._t = 0.0
        near = None if self.table.zero_on_arm else self.table.zero_offsets
        self._encoders = Encoders(self.table, self.limits.speed_limit, P, near)
        self._t_device: float | None = None
        if self.interrupts is not None:  # a signal a solver swallowed: nothing is sent
            self.interrupts.check()
        gc_was = gc.isenabled()
        try:
            self._arm_and_zero()
            gc.disable()
            self._steps()
        except LatchedFaultError as fault:
            self._to("fault", str(fault))
        except KeyboardInterrupt as exc:
            self._to("stopped", f"interrupted by {signal_label(getattr(exc, 'signum', signal.SIGINT))}")
        except Exception as exc:  # a bug or a transport error: still safe the rig, then report it
            rec.error = exc
            self._to("fault", f"exception: {type(exc).__name__}: {exc}")
        finally:
            if self.interrupts is not None:  # nothing interrupts the safe stop and the writing
                self.interrupts.set_mode("shield")
            if gc_was:
                gc.enable()
            self._safe(rec)
        n = self._n
        for name in ("t", "t_device", "y", "x_hat", "u_demand", "u", "command", "state"):
            setattr(rec, name, getattr(rec, name)[:n])
        for name in ("jitter", "latency", "compute", "overrun"):
            setattr(rec, name, getattr(rec, name)[:n])
        rec.rejected = dict(self.device.rejected)
        return rec

    # ------------------------------------------------------------------ the phases
    def _to(self, state: str, cause: str) -> None:
        rec = self._record
        rec.events.append((self._t, self._k, self.state, state, cause))
        self.notify(f"{state}: {cause}" if state != self.state else cause)
        self.state = state
        if state in ("fault", "stopped"):
            rec.status, rec.message, rec.t_event = state, cause, self._t

    def _arm_and_zero(self) -> None:
        dev, cfg, table = self.device, self.config, self.table
        self._to("disabled", f"device open ({'lock-step' if dev.lockstep else 'real time'})")
        if self.interrupts is not None:  # from here a signal stops the run safely
            self.interrupts.set_mode("stop")
        if not dev.arm():
            flags = ", ".join(flag_names(dev.status)) or "none"
            raise LatchedFaultError(f"the device refused to arm (flags: {flags})")
        counts = []
        for _ in range(cfg.zero_samples * 10):
            if not dev.lockstep:  # one reading per period: the device's clock must advance
                time.sleep(cfg.period)
            reading = dev.read()
            dev.write(0.0)
            if reading is not None:
                counts.append(self._take(reading))
            if len(counts) == cfg.zero_samples:
                break
        if len(counts) < cfg.zero_samples:
            raise LatchedFaultError(f"no valid readings while zeroing ({len(counts)} of {cfg.zero_samples})")
        counts = np.array(counts)
        if table.zero_on_arm:
            spread = (counts.max(axis=0) - counts.min(axis=0)) / table.scale
            tol = np.array([cfg.rest_tolerance[0]] + [cfg.rest_tolerance[1]] * (table.n_channels - 1))
            if np.any(spread > tol):
                raise LatchedFaultError(
                    f"the rig is not at rest while zeroing (spread {np.round(spread, 4).tolist()} m, rad)"
                )
            offsets = np.round(counts.mean(axis=0)).astype(np.int64)
            cause = (
                f"armed and zeroed at the {table.pose} pose (the links held there, still): "
                f"offsets {offsets.tolist()}"
            )
        else:
            offsets = np.asarray(table.zero_offsets, dtype=np.int64)
            cause = f"armed with the [device] table's offsets {offsets.tolist()}"
        self._record.offsets = offsets.tolist()
        self._offsets = offsets
        self._to("armed", cause)
        self._to("waiting", f"waiting for the start condition ({cfg.start})")

    def _steps(self) -> None:
        dev, rec, cfg, lim = self.device, self._record, self.config, self.limits
        P = cfg.period
        clock = time.perf_counter
        lockstep = dev.lockstep
        est = self.controller.estimator
        est = est.start() if est is not None else None
        x_pred: np.ndarray | None = None
        y_prev = t_dev_prev = None
        vel = np.zeros(self.table.n_channels)
        u_held = 0.0  # the force the drive holds (N)
        u_law = 0.0  # the controller's last force, held between its samples
        t_last_valid = 0.0
        t_run = None
        tick_run = 0
        t_hint = 1.0  # the next waiting hint (s of loop time), once a second
        t0 = clock()
        k = tick = 0  # the row of the record, the deadline's index
        n_max = rec.t.size
        while k < n_max:
            deadline = tick * P
            if not lockstep:
                wake = _wait_until(t0 + deadline, cfg.spin, clock)
                rec.jitter[k] = wake - (t0 + deadline)
            start = clock()
            self._k, self._t, self._n = k, deadline, k + 1
            rec.t[k] = deadline
            rec.state[k] = STATES.index(self.state)
            if self.interrupts is not None and self.interrupts.received:  # one a solver swallowed
                raise Interrupted(self.interrupts.first)
            reading = dev.read()
            sent = None
            if reading is None:
                if deadline - t_last_valid > lim.stale_periods * P + 1e-9:
                    raise LatchedFaultError(
                        f"stale reading: no valid one for {(deadline - t_last_valid) * 1e3:.1f} ms "
                        f"(limit {lim.stale_periods:g} periods)"
                    )
            else:
                counts = self._take(reading, armed=True)
                t_last_valid = deadline
                y = self.table.measurement(counts, self._offsets)
                rec.t_device[k], rec.y[k] = reading.t_device, y
                c0 = clock()
                if est is not None:
                    if x_pred is None:
                        x_pred = _state(y, np.zeros_like(y))
                    x_hat = est.update(x_pred, y)
                else:
                    if y_prev is not None:
                        dt = max(reading.t_device - t_dev_prev, 1e-9)
                        vel = velocity_estimate(vel, y, y_prev, dt, cfg.velocity_tau)
                    y_prev, t_dev_prev = y, reading.t_device
                    x_hat = _state(y, vel)
                rec.x_hat[k] = x_hat
                self._check_limits(x_hat)
                if self.state == "waiting" and self._start_met(x_hat):
                    self._to("running", f"start condition met ({cfg.start})")
                    t_run, tick_run = deadline, tick
                    rec.t_run = deadline
                    rec.state[k] = STATES.index("running")
                elif self.state == "waiting" and deadline >= t_hint:
                    self.notify(f"waiting for the start condition ({cfg.start}): {self._missing(x_hat)}")
                    t_hint = deadline + 1.0
                u = 0.0
                if self.state == "running":
                    if (tick - tick_run) % self.every == 0:
                        u_law = float(self.controller(deadline - t_run, x_hat))
                    demand = u_law
                    rec.u_demand[k] = demand
                    if not math.isfinite(demand) or abs(demand) > lim.u_fault:
                        raise LatchedFaultError(
                            f"force limit: the controller demands {demand:.3g} N (limit {lim.u_fault:g} N)"
                        )
                    u = float(np.clip(demand, -lim.u_max, lim.u_max))
                sent = self.table.command(u)
                compute = clock() - c0
                dev.write(sent)
                c1 = clock()
                rec.latency[k] = c1 - start
                u_held = self.table.force(sent)
                rec.u[k], rec.command[k] = u_held, sent
                if est is not None:  # the filter's prediction, after the command is out
                    x_pred = est.predict(x_hat, u_held)
                rec.compute[k] = compute + clock() - c1
            if reading is None and est is not None and x_pred is not None:
                x_pred = est.predict(x_pred, u_held)  # no reading: the model alone, force held
            if self.state == "waiting" and deadline > cfg.wait_timeout:
                self._to(
                    "stopped", f"the start condition ({cfg.start}) was not met in {cfg.wait_timeout:g} s"
                )
                return
            if self.state == "running" and deadline - t_run >= cfg.duration - 1e-9:
                self._to("stopped", f"end of the run ({cfg.duration:g} s)")
                return
            if not lockstep:
                now = clock()
                rec.overrun[k] = now > t0 + (tick + 1) * P
                behind = int((now - t0) / P) - (tick + 1)
                if behind >= 1:  # a whole period behind: skip to the next deadline
                    rec.skipped += behind
                    tick += behind
            k += 1
            tick += 1
        self._to("stopped", "the record is full")

    def _check_limits(self, x: np.ndarray) -> None:
        lim = self.limits
        if abs(x[0]) > lim.x_limit:
            raise LatchedFaultError(f"cart limit: |x| = {abs(x[0]):.3f} m > {lim.x_limit:g} m")
        speed = np.abs(x[3::2])
        if np.any(speed > lim.speed_limit):
            raise LatchedFaultError(f"link speed limit: {speed.max():.1f} rad/s > {lim.speed_limit:g} rad/s")

    def _take(self, reading: Reading, armed: bool = False) -> np.ndarray:
        """The unwrapped counts of ``reading`` after its checks (see the module docstring);
        ``armed``: the device must report itself armed, its watchdog quiet."""
        values = {"device time": reading.t_device, "applied command": reading.applied}
        values.update({channel_name(i): c for i, c in enumerate(np.asarray(reading.counts, dtype=float))})
        bad = [f"{name} = {value}" for name, value in values.items() if not math.isfinite(value)]
        if bad:
            raise LatchedFaultError(f"a reading that is not finite: {', '.join(bad)}")
        t_prev, self._t_device = self._t_device, reading.t_device
        if t_prev is not None and reading.t_device < t_prev:
            raise LatchedFaultError(
                f"the board rebooted: its clock went back from {t_prev:.3f} s to {reading.t_device:.3f} s "
                "(its counters start over; the run is not resumed)"
            )
        if armed and (not reading.flags & ARMED or reading.flags & WATCHDOG):
            why = "its watchdog fired" if reading.flags & WATCHDOG else "it is disarmed (rebooted or stopped)"
            flags = ", ".join(flag_names(reading.flags)) or "none"
            raise LatchedFaultError(f"the device reports that {why}; flags: {flags}")
        return self._encoders.update(reading.counts, reading.t_device)

    def _missing(self, x: np.ndarray) -> str:
        """What keeps the start condition from holding at state ``x``, for the user."""
        cfg = self.config
        pose = 0.0 if cfg.start == "upright" else math.pi
        what = []
        for i, angle in enumerate(x[2::2], start=1):
            off = abs(float(wrap_angle(angle - pose)))
            if off >= cfg.start_angle:
                hint = "lift it" if cfg.start == "upright" else "let it hang"
                what.append(f"link {i} is {math.degrees(off):.0f} deg from {cfg.start}: {hint}")
        if cfg.start == "hanging":
            for i, speed in enumerate(x[3::2], start=1):
                if abs(speed) >= 0.5:
                    what.append(f"link {i} moves at {abs(speed):.1f} rad/s: let it come to rest")
        return "; ".join(what) or "nearly there"

    def _start_met(self, x: np.ndarray) -> bool:
        cfg = self.config
        if cfg.start == "now":
            return True
        angles = x[2::2]
        if cfg.start == "upright":
            return bool(np.all(np.abs(wrap_angle(angles)) < cfg.start_angle))
        return bool(
            np.all(np.abs(wrap_angle(angles - math.pi)) < cfg.start_angle) and np.all(np.abs(x[3::2]) < 0.5)
        )

    def _safe(self, rec: HilRecord) -> None:
        """Zero force and disarm, whatever ended the run; logged as the last event."""
        dev = self.device
        try:
            dev.write(0.0)
            ok = dev.disarm()
        except Exception as exc:  # the transport itself failed: the device's watchdog takes over
            ok = False
            rec.events.append((self._t, self._k, self.state, self.state, f"disarm failed: {exc}"))
        cause = "zero force sent and disarmed" if ok else "zero force sent; disarm not acknowledged"
        rec.events.append((self._t, self._k, self.state, self.state, cause))


def _state(y: np.ndarray, vel: np.ndarray) -> np.ndarray:
    out = np.empty(2 * y.size)
    out[0::2], out[1::2] = y, vel
    return out


def _wait_until(target: float, spin: float, clock: Any) -> float:
    """Sleep until ``spin`` s before ``target`` (perf_counter s), then spin; the wake-up time."""
    left = target - clock() - spin
    if left > 0:
        time.sleep(left)
    now = clock()
    while now < target:
        now = clock()
    return now
