"""SIGINT and SIGTERM ask the trainer to stop after the current iteration, not kill it.

Python's default SIGINT raises ``KeyboardInterrupt`` wherever the interpreter is, possibly in
the middle of an optimiser step, and SIGTERM ends the process without a checkpoint. Here both
only set a flag; the trainer finishes the iteration, writes ``last.pt`` and returns. A second
signal of the same kind falls back to the default behaviour, so a stuck run can still be
ended from the keyboard.
"""

from __future__ import annotations

import logging
import signal
import threading
from types import FrameType, TracebackType

LOGGER = logging.getLogger(__name__)
HANDLED = (signal.SIGINT, signal.SIGTERM)


class StopSignals:
    """Context manager: while inside, SIGINT/SIGTERM set :attr:`received` instead of killing."""

    def __init__(self) -> None:
        self.received: signal.Signals | None = None
        self._previous: dict[int, object] = {}

    @property
    def requested(self) -> bool:
        return self.received is not None

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.received = signal.Signals(signum)
        LOGGER.warning(
            "%s received: stopping after this iteration and saving a checkpoint "
            "(send it again to stop at once)",
            self.received.name,
        )
        signal.signal(signum, self._previous.get(signum, signal.SIG_DFL))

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
