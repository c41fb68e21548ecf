"""What ``vo_node`` reports about itself: counters, throttled warnings and processing times.

Every message and pair the node sees ends in exactly one counter, so ``pairs`` always
equals ``processed`` + ``failed_frames`` + the pair-level drops, and a lost frame is a
number someone can see rather than a silence. Both node threads count here, so it has its
own lock.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

# ~/status counters: messages received, pairs formed and processed, every reason a frame or
# message is thrown away (the dropped_* and bad_* ones sum to ``dropped``) and the frames
# whose estimate was not finite (``failed_frames``).
COUNTERS = (
    "received_left",
    "received_right",
    "received_left_info",
    "received_right_info",
    "pairs",
    "processed",
    "failed_frames",
    "dropped_busy",
    "dropped_unpaired",
    "dropped_no_camera_info",
    "dropped_size_mismatch",
    "dropped_duplicate_stamp",
    "dropped_reset",
    "bad_encoding",
    "bad_buffer",
    "bad_size",
    "bad_nonfinite",
    "bad_calibration",
    "resets_stamp_backwards",
    "resets_service",
    "internal_errors",
)


class ProcessingTimes:
    """Rolling per-frame processing times (the last ``size`` frames) for mean and p95."""

    def __init__(self, size: int = 200) -> None:
        self._times: deque[float] = deque(maxlen=size)

    def add(self, seconds: float) -> None:
        self._times.append(seconds)

    def summary_ms(self) -> tuple[float, float]:
        """``(mean, p95)`` in milliseconds; NaN before the first frame."""
        if not self._times:
            return math.nan, math.nan
        values = np.asarray(self._times) * 1e3
        return float(values.mean()), float(np.percentile(values, 95))


class NodeStatus:
    """Counters, the last frame's stereo coverage and processing times, behind one lock."""

    def __init__(self, warn_period_s: float) -> None:
        self.warn_period_s = warn_period_s
        self._lock = threading.Lock()
        self._counters: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self._times = ProcessingTimes()
        self._stereo_measured: float | None = None  # of the last frame, when fusion is on
        self._last_warning: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def count(self, counter: str, by: int = 1) -> None:
        with self._lock:
            self._counters[counter] += by

    def processed(self, seconds: float, stereo_measured: float | None) -> None:
        """Count a frame that published, with its processing time."""
        self._times.add(seconds)
        with self._lock:
            self._counters["processed"] += 1
            self._stereo_measured = stereo_measured

    def reject(self, counter: str, text: str, count: bool = True) -> str | None:
        """Count a dropped or bad message; the warning to log, at most once per warn period.

        The warning says how many of the same kind were not warned about since the last one.
        """
        now = time.monotonic()
        with self._lock:
            if count:
                self._counters[counter] += 1
            last = self._last_warning.get(counter)
            if last is not None and now - last < self.warn_period_s:
                self._suppressed[counter] = self._suppressed.get(counter, 0) + 1
                return None
            self._last_warning[counter] = now
            suppressed = self._suppressed.pop(counter, 0)
        more = f" ({suppressed} more since the last warning)" if suppressed else ""
        return f"{counter}: {text}{more}"

    def values(self) -> dict[str, float]:
        """Return the counters, their sum over drops and the processing ms mean and p95.

        With stereo depth fusion, also the fraction of the last frame that stereo measured.
        """
        mean_ms, p95_ms = self._times.summary_ms()
        with self._lock:
            values: dict[str, float] = dict(self._counters)
            if self._stereo_measured is not None:
                values["stereo_measured_fraction"] = self._stereo_measured
        values["dropped"] = sum(v for k, v in values.items() if k.startswith(("dropped", "bad")))
        values["processing_ms_mean"] = mean_ms
        values["processing_ms_p95"] = p95_ms
        return values


def diagnostic_status(values: dict[str, float], name: str, hardware_id: str) -> DiagnosticStatus:
    """Build the ``DiagnosticStatus`` of :meth:`NodeStatus.values`: WARN once anything failed."""
    troubled = values["internal_errors"] or values["failed_frames"]
    return DiagnosticStatus(
        level=DiagnosticStatus.WARN if troubled else DiagnosticStatus.OK,
        name=name,
        message=(
            f"{values['processed']} frames processed, {values['dropped']} dropped, "
            f"{values['failed_frames']} failed"
        ),
        hardware_id=hardware_id,
        values=[
            KeyValue(key=k, value=f"{v:.3f}" if isinstance(v, float) else str(v))
            for k, v in values.items()
        ],
    )
