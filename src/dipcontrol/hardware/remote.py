"""The host side of the wire protocol: a :class:`~dipcontrol.hardware.device.Device` over a transport.

:class:`RemoteDevice` polls for each reading (``POLL``, answered by ``STATE`` with the same
sequence number) and sends commands (``COMMAND``, unanswered). A reply whose sequence number is
not the one awaited is rejected and counted: ``duplicate`` (the number already accepted),
``out_of_order`` (an older one). Frames that fail their checks are counted by the transport
(``crc``, ``length``, ...). A reading whose device time does not advance is ``not_new``.
"""

from __future__ import annotations

import time
from collections import Counter
from types import TracebackType
from typing import Any

import numpy as np

from dipcontrol.errors import ConfigError
from dipcontrol.hardware import protocol as wire
from dipcontrol.hardware.device import ARMED, Reading
from dipcontrol.hardware.transport import open_transport


class RemoteDevice:
    """A board (or the emulator) behind ``udp://HOST:PORT`` or ``serial://PATH``.

    Parameters
    ----------
    url_or_transport : the device URL (:func:`~dipcontrol.hardware.transport.open_transport`)
        or an open transport
    timeout : how long a read waits for its answer (s); the loop sets it from its period
    hello_timeout : how long :meth:`open` waits for the device's INFO (s)
    """

    def __init__(self, url_or_transport: Any, timeout: float = 0.05, hello_timeout: float = 2.0) -> None:
        self.url = url_or_transport if isinstance(url_or_transport, str) else repr(url_or_transport)
        self._source = url_or_transport
        self.transport: Any = None
        self.timeout = timeout
        self.hello_timeout = hello_timeout
        self.seq = 0
        self._accepted = 0  # the sequence number of the last accepted reply
        self._t_last: int | None = None
        self.counts: Counter[str] = Counter()
        self.applied = 0.0
        self.info: dict[str, int] = {}
        self._status = 0

    # ------------------------------------------------------------------ the contract
    @property
    def status(self) -> int:
        """The last status flags the device reported."""
        return self._status

    @property
    def n_channels(self) -> int | None:
        """The encoder channels the device declared in its INFO (None before :meth:`open`)."""
        return self.info.get("n_channels")

    @property
    def lockstep(self) -> bool:
        """Whether the device steps on a simulated clock (its INFO says)."""
        return bool(self.info.get("lockstep"))

    @property
    def period(self) -> float | None:
        """The device's lock-step period (s), None in real time."""
        return self.info["period_us"] * 1e-6 if self.lockstep else None

    def open(self) -> None:
        """Open the transport and greet the device (HELLO -> INFO), or one-line ConfigError."""
        if self.transport is None:
            self.transport = open_transport(self._source) if isinstance(self._source, str) else self._source
        deadline = time.perf_counter() + self.hello_timeout
        while time.perf_counter() < deadline:
            info = self.hello(timeout=0.2)
            if info is not None:
                self.info = info
                return
        self.close()
        raise ConfigError(
            f"no device answers at {self.url} within {self.hello_timeout:g} s; "
            "start it (dipcontrol emulate --port N) or check the address"
        )

    def close(self) -> None:
        """Close the transport."""
        if self.transport is not None:
            self.transport.close()
            self.transport = None

    def read(self) -> Reading | None:
        """Poll and wait up to ``timeout`` for the answer; None when no valid one came."""
        self.seq += 1
        self._send(wire.POLL)
        frame = self._await(wire.STATE, self.timeout)
        if frame is None:
            return None
        flags, applied, counts = self._parse_state(frame)
        if flags is None:
            return None
        if self._t_last is not None and frame.time_us <= self._t_last and flags & ARMED:
            self.counts["not_new"] += 1
            return None
        self._t_last = frame.time_us
        self.applied = applied
        return Reading(frame.time_us * 1e-6, np.asarray(counts, dtype=np.int64), flags, applied)

    def write(self, command: float) -> None:
        """Send a command (drive units), under the current sequence number."""
        self._send(wire.COMMAND, wire.command_payload(command))

    def arm(self) -> bool:
        """Arm the drive; True when it acknowledged with its ARMED flag."""
        return self._order(wire.ARM, want_armed=True)

    def disarm(self) -> bool:
        """Zero and disarm the drive (clears a latched watchdog); True when acknowledged."""
        return self._order(wire.DISARM, want_armed=False)

    def __enter__(self) -> RemoteDevice:
        self.open()
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        try:
            if self.transport is not None:
                self.write(0.0)
                self.disarm()
        finally:
            self.close()

    # ------------------------------------------------------------------ helpers
    def hello(self, timeout: float = 0.2) -> dict[str, int] | None:
        """The device's INFO (configuration and counters), or None when it does not answer."""
        self.seq += 1
        self._send(wire.HELLO)
        frame = self._await(wire.INFO, timeout)
        if frame is None:
            return None
        try:
            return wire.parse_info(frame.payload)
        except wire.FrameError:
            self.counts["length"] += 1
            return None

    @property
    def rejected(self) -> dict[str, int]:
        """Rejected frames by reason: the transport's checks and the sequence checks."""
        out = Counter(self.transport.rejected if self.transport is not None else {})
        out.update(self.counts)
        return dict(out)

    def _send(self, kind: int, payload: bytes = b"") -> None:
        now_us = int(time.perf_counter() * 1e6)
        self.transport.send(wire.Frame(kind, self.seq, now_us, payload))

    def _await(self, kind: int, timeout: float) -> wire.Frame | None:
        """The reply of ``kind`` to the current sequence number within ``timeout``; others counted."""
        deadline = time.perf_counter() + timeout
        while True:
            got = self.transport.receive(max(0.0, deadline - time.perf_counter()))
            if got is None:
                return None
            frame = got[0]
            if frame.seq == self.seq and frame.type == kind:
                self._accepted = frame.seq
                return frame
            if frame.seq == self._accepted:
                self.counts["duplicate"] += 1
            elif frame.seq < self.seq:
                self.counts["out_of_order"] += 1
            else:
                self.counts["unexpected"] += 1

    def _parse_state(self, frame: wire.Frame) -> tuple[Any, float, tuple[int, ...]]:
        try:
            flags, applied, counts = wire.parse_state(frame.payload)
        except wire.FrameError:
            self.counts["length"] += 1
            return None, 0.0, ()
        if len(counts) != self.info.get("n_channels", len(counts)):  # not the declared layout
            self.counts["channels"] += 1
            return None, 0.0, ()
        self._status = flags
        return flags, applied, counts

    def _order(self, kind: int, want_armed: bool, tries: int = 5) -> bool:
        for _ in range(tries):
            self.seq += 1
            self._send(kind)
            frame = self._await(wire.STATE, max(self.timeout, 0.1))
            if frame is not None:
                flags, applied, _ = self._parse_state(frame)
                if flags is not None:
                    self.applied = applied
                    if kind == wire.ARM:
                        self._t_last = None  # a new run: the device time starts afresh
                    return bool(flags & ARMED) == want_armed
        return False
