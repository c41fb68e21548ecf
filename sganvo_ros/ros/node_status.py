"""What ``vo_node`` reports about itself: counters, throttled warnings, health and times.

Every message and pair the node sees ends in exactly one counter, so ``pairs`` always
equals ``processed`` + ``failed_frames`` + the pair-level drops, and a lost frame is a
number someone can see rather than a silence. Both node threads count here, so it has its
own lock.

Health is the level of the ``/diagnostics`` status, with the first reason as its message:
ERROR while an internal error (a bug: one message or frame lost to an exception) happened in
the last ``RECENT_S`` seconds; it clears after that, because the node goes on and an alarm
that never clears is soon ignored, and ``internal_errors`` keeps the count. WARN while pairs
wait for CameraInfo, while no stereo pair came for ``stale_input_s`` (counted from the start
until the first), while tracking is lost, for ``RECENT_S`` seconds after a failed frame, and
while the last frame's stereo residual or the share of input dropped in the last
``RECENT_S`` seconds is above its limit.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from sganvo_ros.ros.node_settings import NodeSettings
from sganvo_ros.vo.odometer import OdometryEstimate

RECENT_S = 10.0  # window of the drop rate, and how long a failure or internal error shows

# Counters: messages received, pairs formed and processed, every reason a frame or message is
# thrown away (the dropped_* and bad_* ones sum to ``dropped``), the frames whose estimate was
# not finite (``failed_frames``) and the processed frames that lost tracking (``lost_frames``).
COUNTERS = (
    "received_left",
    "received_right",
    "received_left_info",
    "received_right_info",
    "pairs",
    "processed",
    "failed_frames",
    "lost_frames",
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
_DROPS = ("dropped", "bad")  # prefixes of the counters of thrown-away input
_TROUBLES = ("internal_errors", "failed_frames")  # shown for RECENT_S with their last text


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
    """Counters, the last frame's residuals, recent outcomes and times, behind one lock.

    ``clock``: monotonic seconds (tests pass their own).
    """

    def __init__(
        self, warn_period_s: float, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.warn_period_s = warn_period_s
        self._clock = clock
        self._lock = threading.Lock()
        self._counters: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self._times = ProcessingTimes()
        self._started = clock()
        self._last_pair: float | None = None
        self._camera_frame = ""  # frame_id of the last left image paired
        self._waiting_for_camera_info = False
        self._outcomes: deque[tuple[float, bool]] = deque()  # (when, dropped), last RECENT_S
        self._last_trouble: dict[str, tuple[float, str]] = {}  # counter -> (when, text)
        self._last_frame: OdometryEstimate | None = None
        self._last_warning: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def count(self, counter: str, by: int = 1) -> None:
        with self._lock:
            self._add(counter, by, "")

    def pair_formed(self, frame_id: str) -> None:
        """Count a stereo pair: the input is alive, from the camera ``frame_id``."""
        with self._lock:
            self._add("pairs", 1, "")
            self._last_pair = self._clock()
            self._camera_frame = frame_id

    def waiting_for_camera_info(self, waiting: bool) -> None:
        """Say whether the newest pair is parked until a CameraInfo arrives."""
        with self._lock:
            self._waiting_for_camera_info = waiting

    def processed(self, seconds: float, estimate: OdometryEstimate) -> None:
        """Count a frame that published, with its processing time."""
        self._times.add(seconds)
        with self._lock:
            self._add("processed", 1, "")
            self._last_frame = estimate

    def reject(self, counter: str, text: str, count: bool = True) -> str | None:
        """Count a dropped or bad message; the warning to log, at most once per warn period.

        The warning says how many of the same kind were not warned about since the last one.
        """
        with self._lock:
            now = self._clock()
            if count:
                self._add(counter, 1, text)
            last = self._last_warning.get(counter)
            if last is not None and now - last < self.warn_period_s:
                self._suppressed[counter] = self._suppressed.get(counter, 0) + 1
                return None
            self._last_warning[counter] = now
            suppressed = self._suppressed.pop(counter, 0)
        more = f" ({suppressed} more since the last warning)" if suppressed else ""
        return f"{counter}: {text}{more}"

    def _add(self, counter: str, by: int, text: str) -> None:
        """Count, and note the outcome for the drop rate and the failure's time (lock held)."""
        now = self._clock()
        self._counters[counter] += by
        if counter in _TROUBLES:
            self._last_trouble[counter] = (now, text)
        if counter.startswith(_DROPS) or counter == "processed":
            self._outcomes.extend([(now, counter != "processed")] * by)
        while self._outcomes and now - self._outcomes[0][0] > RECENT_S:
            self._outcomes.popleft()

    @property
    def camera_frame(self) -> str:
        with self._lock:
            return self._camera_frame

    def values(self) -> dict[str, float]:
        """Return the counters, their sum over drops and the processing ms mean and p95.

        Also the share of input dropped in the last ``RECENT_S`` s (``drop_rate``, NaN
        without input), the last frame's residuals, and with stereo depth fusion the
        fraction of the last frame that stereo measured.
        """
        mean_ms, p95_ms = self._times.summary_ms()
        with self._lock:
            values: dict[str, float] = dict(self._counters)
            values["drop_rate"] = self._drop_rate()
            frame = self._last_frame
        if frame is not None:
            for key, value in (
                ("stereo_residual", frame.stereo_residual),
                ("photometric_residual", frame.photometric_residual),
                ("stereo_measured_fraction", frame.stereo_measured),
            ):
                if value is not None:
                    values[key] = value
        values["dropped"] = sum(v for k, v in self._counters.items() if k.startswith(_DROPS))
        values["processing_ms_mean"] = mean_ms
        values["processing_ms_p95"] = p95_ms
        return values

    def _drop_rate(self) -> float:
        """Return the dropped share of the outcomes of the last ``RECENT_S`` s (lock held)."""
        now = self._clock()
        recent = [dropped for when, dropped in self._outcomes if now - when <= RECENT_S]
        return sum(recent) / len(recent) if recent else math.nan

    def problems(
        self, settings: NodeSettings, resolve: Callable[[str], str]
    ) -> list[tuple[bytes, str]]:
        """``(level, reason)`` of everything wrong now, the errors first (see the module doc).

        ``resolve`` turns a topic parameter into the name the node subscribed to.
        """
        with self._lock:
            now = self._clock()
            troubles = {
                k: (now - when, text)
                for k, (when, text) in self._last_trouble.items()
                if now - when <= RECENT_S
            }
            waiting, last_pair, frame = (
                self._waiting_for_camera_info,
                self._last_pair,
                self._last_frame,
            )
            drop_rate = self._drop_rate()
        found: list[tuple[bytes, str]] = []
        if "internal_errors" in troubles:
            age, text = troubles["internal_errors"]
            found.append((DiagnosticStatus.ERROR, f"internal error {age:.0f} s ago: {text}"))
        if waiting:
            found.append(
                (
                    DiagnosticStatus.WARN,
                    f"waiting for CameraInfo on {resolve(settings.left_camera_info_topic)} "
                    f"and {resolve(settings.right_camera_info_topic)}",
                )
            )
        if last_pair is None and now - self._started > settings.stale_input_s:
            found.append(
                (
                    DiagnosticStatus.WARN,
                    f"no stereo pair yet on {resolve(settings.left_image_topic)} and "
                    f"{resolve(settings.right_image_topic)}",
                )
            )
        elif last_pair is not None and now - last_pair > settings.stale_input_s:
            found.append(
                (
                    DiagnosticStatus.WARN,
                    f"input stale: no stereo pair for {now - last_pair:.1f} s "
                    f"(stale_input_s {settings.stale_input_s:g})",
                )
            )
        if frame is not None and frame.tracking_lost:
            found.append((DiagnosticStatus.WARN, f"tracking lost: {frame.lost_reason}"))
        if "failed_frames" in troubles:
            age, text = troubles["failed_frames"]
            found.append((DiagnosticStatus.WARN, f"frame failed {age:.0f} s ago: {text}"))
        residual = None if frame is None else frame.stereo_residual
        if residual is not None and residual > settings.warn_stereo_residual:
            found.append(
                (
                    DiagnosticStatus.WARN,
                    f"stereo residual {residual:.3f} > warn_stereo_residual "
                    f"{settings.warn_stereo_residual:g}",
                )
            )
        if drop_rate > settings.warn_drop_rate:
            found.append(
                (
                    DiagnosticStatus.WARN,
                    f"{drop_rate:.0%} of the input of the last {RECENT_S:g} s dropped "
                    f"(warn_drop_rate {settings.warn_drop_rate:g})",
                )
            )
        return found


def diagnostic_status(
    values: dict[str, float],
    problems: list[tuple[bytes, str]],
    name: str,
    hardware_id: str,
) -> DiagnosticStatus:
    """Build the ``DiagnosticStatus``: the worst level of ``problems``, the first as message.

    ``values`` (:meth:`NodeStatus.values`) become the key-values; with no problem the level
    is OK and the message sums up the counts.
    """
    if problems:
        level = max(level for level, _ in problems)
        message = problems[0][1]
    else:
        level = DiagnosticStatus.OK
        message = (
            f"tracking: {values['processed']} frames processed, {values['dropped']} dropped, "
            f"{values['failed_frames']} failed, {values['lost_frames']} lost"
        )
    return DiagnosticStatus(
        level=level,
        name=name,
        message=message,
        hardware_id=hardware_id,
        values=[
            KeyValue(key=k, value=f"{v:.3f}" if isinstance(v, float) else str(v))
            for k, v in values.items()
        ],
    )
