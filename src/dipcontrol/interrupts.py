"""SIGINT and SIGTERM around a hardware run: abort before arming, a safe stop after.

:class:`SignalGuard` turns both signals into :class:`Interrupted` (a ``KeyboardInterrupt`` that
names its signal), in three modes that the run passes in order:

- ``abort`` (loading, design, planning, the device handshake): every signal raises, so that
  the run ends at once with nothing armed. A solver that swallows the exception (CasADi's
  IPOPT catches it inside a solve and returns) cannot hide it: :func:`raise_pending`, called
  after each solve, and :meth:`SignalGuard.check`, after the design and before arming, raise
  for any signal received;
- ``stop`` (from the arming on): the first signal raises (the loop's safe stop), later ones
  are only recorded;
- ``shield`` (the safe stop and the writing of the run folder): signals are only recorded, so
  that nothing interrupts them.

The exit code of a signalled run is ``128 + signum`` (130 SIGINT, 143 SIGTERM).
"""

from __future__ import annotations

import signal
import threading
from types import FrameType, TracebackType

MODES = ("abort", "stop", "shield")
"""The guard's modes, in the order a run passes them."""
BEFORE_ARMING = " before arming: nothing was armed or commanded"
"""What an interruption in the ``abort`` mode adds to its message."""
_ACTIVE: list[SignalGuard] = []  # the guards entered, innermost last


def raise_pending() -> None:
    """Raise :class:`Interrupted` if the innermost active guard is in ``abort`` mode and got a
    signal (one a solver swallowed); no guard: nothing. Call it after a solve."""
    if _ACTIVE and _ACTIVE[-1].mode == "abort":
        _ACTIVE[-1].check()


def signal_label(signum: int) -> str:
    """The signal's name for a message: ``"SIGINT (Ctrl-C)"``, ``"SIGTERM"``."""
    name = signal.Signals(signum).name
    return f"{name} (Ctrl-C)" if signum == signal.SIGINT else name


class Interrupted(KeyboardInterrupt):
    """A signal that ends a run: ``signum``, its ``exit_code`` (128 + signum) and a message."""

    def __init__(self, signum: int = signal.SIGINT, when: str = "") -> None:
        self.signum = int(signum)
        self.when = when
        super().__init__(f"interrupted by {signal_label(self.signum)}{when}")

    @property
    def exit_code(self) -> int:
        """The process's exit code for this signal (128 + signum)."""
        return 128 + self.signum


class SignalGuard:
    """SIGINT and SIGTERM as :class:`Interrupted`, by mode (see the module docstring).

    A context manager: entering installs the handlers (in the main thread only, where Python
    runs them), leaving restores the previous ones.
    """

    def __init__(self, signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> None:
        self.signals = signals
        self.mode = "abort"
        self.received: list[int] = []
        self._previous: dict[int, object] = {}

    def __enter__(self) -> SignalGuard:
        if threading.current_thread() is threading.main_thread():
            for sig in self.signals:
                self._previous[sig] = signal.signal(sig, self._handle)
        _ACTIVE.append(self)
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()
        if self in _ACTIVE:
            _ACTIVE.remove(self)

    @property
    def first(self) -> int | None:
        """The first signal received (None: none)."""
        return self.received[0] if self.received else None

    def set_mode(self, mode: str) -> None:
        """Enter ``mode`` (one of :data:`MODES`)."""
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        self.mode = mode

    def check(self) -> None:
        """Raise :class:`Interrupted` if any signal was received (one a solver swallowed)."""
        if self.received:
            raise Interrupted(self.received[0], BEFORE_ARMING if self.mode == "abort" else "")

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.received.append(signum)
        if self.mode == "shield":
            return
        when = BEFORE_ARMING if self.mode == "abort" else ""
        if self.mode == "stop":
            self.mode = "shield"  # only the first signal after arming stops the run
        raise Interrupted(signum, when)
