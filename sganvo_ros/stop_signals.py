"""SIGINT and SIGTERM ask a long-running program to stop cleanly, not kill it.

Python's default SIGINT raises ``KeyboardInterrupt`` wherever the interpreter is (in the
middle of an optimiser step, or of writing a trajectory), and SIGTERM, which docker and
systemd send, ends the process with nothing saved. Inside :class:`StopSignals` both only
note the signal; the trainer finishes its iteration and writes ``last.pt``, ``vo_node``
leaves its spin loop and writes its trajectory. A second signal of the same kind takes the
default behaviour again, so a stuck program can still be ended from the keyboard.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from types import FrameType, TracebackType

HANDLED = (signal.SIGINT, signal.SIGTERM)


class StopSignals:
    """Context manager: while inside, SIGINT/SIGTERM set :attr:`received` instead of killing.

    ``announce(signal)`` is called once per signal, to tell the user what happens next.
    Python takes signals in the main thread only; elsewhere nothing changes.
    """

    def __init__(self, announce: Callable[[signal.Signals], None] | None = None) -> None:
        self.received: signal.Signals | None = None
        self._announce = announce
        self._previous: dict[int, object] = {}

    @property
    def requested(self) -> bool:
        return self.received is not None

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.received = signal.Signals(signum)
        signal.signal(signum, self._previous.get(signum, signal.SIG_DFL))
        if self._announce is not None:
            self._announce(self.received)

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for signum in HANDLED:
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)
        self._previous.clear()
