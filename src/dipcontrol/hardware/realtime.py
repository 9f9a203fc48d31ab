"""Real-time scheduling of the loop's (or the emulator's) process: SCHED_FIFO, locked memory, a core.

:class:`RealtimeRequest` asks Linux for three things and :meth:`RealtimeRequest.apply` records
what it got:

- the ``SCHED_FIFO`` policy at a priority (1 to 99; ``os.sched_setscheduler``): the loop
  preempts every normal process. The kernel's real-time throttling still lets FIFO tasks take
  only 95 % of each second (``/proc/sys/kernel/sched_rt_runtime_us``): the loop sleeps for most
  of each period, so it never meets that limit. Ask for it after the design (a CPU-bound plan
  at FIFO priority would be throttled, and starve the machine);
- locked memory (``mlockall(MCL_CURRENT | MCL_FUTURE)`` through :mod:`ctypes`): no page fault
  stalls a step;
- one core (``os.sched_setaffinity``): by default the last core the process may use for the
  loop, the first for the emulator, so that the two do not share one.

Refused (not root and no ``ulimit -r``, no ``CAP_IPC_LOCK``, another OS), the request raises a
one-line :class:`~dipcontrol.errors.ConfigError` unless it is ``optional``; then the process
goes on at normal priority and the record says what was refused.
"""

from __future__ import annotations

import ctypes
import os
from dataclasses import dataclass
from typing import Any

from dipcontrol.errors import ConfigError

MCL_CURRENT, MCL_FUTURE = 1, 2
"""mlockall's flags (Linux)."""
POLICIES = {0: "SCHED_OTHER", 1: "SCHED_FIFO", 2: "SCHED_RR", 3: "SCHED_BATCH", 5: "SCHED_IDLE"}
"""Linux scheduling policies by number."""


def current_policy() -> dict[str, Any]:
    """The process's scheduling now: ``policy`` name, ``priority`` and ``cpus``."""
    try:
        policy = POLICIES.get(os.sched_getscheduler(0), "unknown")
        priority = os.sched_getparam(0).sched_priority
        cpus = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return {"policy": "unknown", "priority": 0, "cpus": []}
    return {"policy": policy, "priority": priority, "cpus": cpus}


def lock_memory() -> str:
    """``mlockall(MCL_CURRENT | MCL_FUTURE)``; "" when done, else why not."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            return ""
        return os.strerror(ctypes.get_errno())
    except (AttributeError, OSError) as exc:  # no libc (not Linux)
        return str(exc)


@dataclass(frozen=True)
class RealtimeRequest:
    """SCHED_FIFO at ``priority`` (1 to 99), memory locked, pinned to ``cpu`` (None: the last
    core allowed, or the first with ``first_cpu``); ``optional``: a refusal is recorded, not
    raised."""

    priority: int = 50
    optional: bool = False
    cpu: int | None = None
    first_cpu: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.priority, int) and 1 <= self.priority <= 99):
            raise ConfigError(f"--rt takes a SCHED_FIFO priority from 1 to 99, got {self.priority!r}")

    def apply(self) -> dict[str, Any]:
        """Ask for it; the scheduling got (:func:`current_policy`, ``memory_locked``,
        ``requested``, ``refused``: what was refused, "" if nothing), or a one-line ConfigError."""
        refused = []
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
        except (AttributeError, OSError) as exc:
            refused.append(f"SCHED_FIFO {self.priority} ({getattr(exc, 'strerror', None) or exc})")
        problem = lock_memory()
        locked = not problem
        if problem:
            refused.append(f"mlockall ({problem})")
        try:
            allowed = sorted(os.sched_getaffinity(0))
            cpu = self.cpu if self.cpu is not None else allowed[0 if self.first_cpu else -1]
            os.sched_setaffinity(0, {cpu})
        except (AttributeError, OSError) as exc:
            refused.append(f"pinning to a core ({getattr(exc, 'strerror', None) or exc})")
        if refused and not self.optional:
            raise ConfigError(
                f"real-time scheduling refused: {'; '.join(refused)}; run as root (or give the user "
                "an rtprio and memlock limit), or add --rt-optional to go on at normal priority"
            )
        return {**current_policy(), "memory_locked": locked, "requested": True, "refused": "; ".join(refused)}


def describe(got: dict[str, Any]) -> str:
    """One line of what :meth:`RealtimeRequest.apply` got."""
    cpus = ",".join(str(c) for c in got.get("cpus", []))
    line = (
        f"{got['policy']} {got['priority']}, memory {'locked' if got.get('memory_locked') else 'not locked'}"
    )
    line += f", cpu {cpus}"
    return line + (f" (refused: {got['refused']})" if got.get("refused") else "")
