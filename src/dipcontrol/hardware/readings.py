"""What the loop checks of the board's encoder counts before it converts them.

:class:`Encoders` keeps a board's 32-bit counters (the wire's i32, :data:`COUNTER_BITS`)
unwrapped across their wrap-around, and latches an encoder-jump fault
(:class:`LatchedFaultError`) when a channel moves more than the speed limit allows between two
readings: a glitch, a slipped encoder or a counter that started over.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dipcontrol.hardware.device import DeviceConfig

COUNTER_BITS = 32
"""Width of a board's encoder counters (the wire's i32): they wrap modulo 2**32."""


class LatchedFaultError(Exception):
    """A latched limit or a device fault: ends the loop's run in the fault state with its cause."""


def channel_name(i: int) -> str:
    """The name of encoder channel ``i``: the cart, then the links from 1."""
    return "cart" if i == 0 else f"link {i}"


class Encoders:
    """A board's 32-bit counters, unwrapped, with the jump between two readings checked.

    ``near``: the first reading is unwrapped nearest these counts (the table's offsets), else
    taken as it is. A channel may move ``speed_limit`` (rad/s, the cart's m/s) times the time
    since the last reading (at least one ``period``), in its counts, plus one count of noise.
    """

    def __init__(self, table: DeviceConfig, speed_limit: float, period: float, near: Any = None) -> None:
        self.rate = speed_limit * table.scale  # counts/s per channel
        self.period = period
        self.near = None if near is None else np.asarray(near, dtype=np.int64)
        self.raw: np.ndarray | None = None
        self.counts: np.ndarray | None = None
        self.t = 0.0

    def update(self, raw: Any, t: float) -> np.ndarray:
        """The unwrapped counts (int64) of the raw counts ``raw`` read at device time ``t`` (s)."""
        raw = np.asarray(raw, dtype=np.int64)
        if self.raw is None:
            base = np.zeros_like(raw) if self.near is None else self.near
            counts = base + _wrapped(raw - base)
        else:
            step = _wrapped(raw - self.raw)
            dt = max(t - self.t, self.period)
            limit = self.rate * dt + 1.0
            over = np.flatnonzero(np.abs(step) > limit)
            if over.size:
                i = int(over[0])
                raise LatchedFaultError(
                    f"encoder jump: {channel_name(i)} moved {int(step[i])} counts in {dt * 1e3:.1f} ms "
                    f"(limit {limit[i]:.0f}: speed_limit over that time); a glitch or a slipped encoder"
                )
            counts = self.counts + step
        self.raw, self.counts, self.t = raw, counts, t
        return counts


def _wrapped(step: np.ndarray) -> np.ndarray:
    """Differences of counters modulo 2**COUNTER_BITS, in [-2**31, 2**31)."""
    half = 1 << (COUNTER_BITS - 1)
    return (step + half) % (1 << COUNTER_BITS) - half
