"""Stream stereo frames out of one rosbag2 (a folder, or a bare ``.mcap`` / ``.db3`` file).

Without ``topics`` the reader takes DESIGN's colour topics, or the gray ones
(``/kitti/camera_gray_*``) where the bag has only those; either way it logs which. Left and
right images are paired by header stamp within a tolerance; the camera model is the
latest ``CameraInfo`` of each side (intrinsics from the left ``P``, the baseline from the right
``P``); the ground truth is the odometry message nearest in stamp, within the same tolerance.
Only a few messages are held at any time, so memory does not grow with the bag.
"""

from __future__ import annotations

import logging
import sqlite3
import struct
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.errors import ReaderError
from rosbags.serde import SerdeError

from sganvo_ros.data import ros_messages as msgs
from sganvo_ros.data.camera_pair import COLOR, GRAY
from sganvo_ros.data.errors import DataError
from sganvo_ros.data.frame import StereoFrame
from sganvo_ros.data.kitti import baseline_from_projection
from sganvo_ros.data.topics import StereoTopics

LOG = logging.getLogger(__name__)

DEFAULT_TOLERANCE_S = 0.01
# Messages waiting for a partner (an image, a CameraInfo, a later odometry stamp) at most.
MAX_PENDING = 16
MAX_ODOMETRY = 1024

# What rosbags and the CDR decoder raise on a truncated or damaged file.
_DAMAGE = (
    ReaderError,
    SerdeError,
    struct.error,
    EOFError,
    OSError,
    sqlite3.Error,
    ValueError,
    ArithmeticError,
    MemoryError,
    TypeError,
    IndexError,
    KeyError,
    AssertionError,
)


def bag_topics(reader: Reader) -> dict[str, str]:
    return {conn.topic: conn.msgtype for conn in reader.connections}


def _describe(topics: dict[str, str]) -> str:
    if not topics:
        return "the bag has no topics"
    return "topics in the bag: " + ", ".join(f"{t} ({m})" for t, m in sorted(topics.items()))


@dataclass
class _Camera:
    intrinsics: np.ndarray | None = None
    left_projection: np.ndarray | None = None
    right_projection: np.ndarray | None = None

    @property
    def ready(self) -> bool:
        return self.intrinsics is not None and self.right_projection is not None


@dataclass
class _State:
    frames: int = 0
    dropped_left: int = 0
    dropped_right: int = 0
    without_ground_truth: int = 0
    pending: deque = field(default_factory=deque)


class StereoBagReader:
    """Iterate the stereo frames of one bag; ``for frame in StereoBagReader(path): ...``."""

    def __init__(
        self,
        path: str | Path,
        topics: StereoTopics | None = None,
        tolerance_s: float = DEFAULT_TOLERANCE_S,
    ) -> None:
        self.path = Path(path)
        self.tolerance_ns = int(round(tolerance_s * 1e9))
        reader = self._open()
        try:
            self.available_topics = bag_topics(reader)
        finally:
            reader.close()
        self.topics = topics or self._kitti_topics(self.available_topics)
        self.has_ground_truth = self._check_topics(self.available_topics)

    def _open(self) -> Reader:
        if not self.path.exists():
            raise DataError(f"{self.path}: no such bag")
        try:
            reader = Reader(self.path)
            reader.open()
        except (FileNotFoundError, *_DAMAGE) as err:
            raise DataError(f"{self.path}: cannot read bag ({err})") from None
        return reader

    def _kitti_topics(self, available: dict[str, str]) -> StereoTopics:
        """DESIGN's colour topics, or the gray ones where the bag has gray and no colour."""
        pair = COLOR
        if COLOR.topics.left_image not in available and GRAY.topics.left_image in available:
            pair = GRAY
        LOG.info("%s: reading the %s camera topics", self.path, pair.name)
        return pair.topics

    def _check_topics(self, available: dict[str, str]) -> bool:
        expected = {
            self.topics.left_image: msgs.IMAGE,
            self.topics.right_image: msgs.IMAGE,
            self.topics.left_info: msgs.CAMERA_INFO,
            self.topics.right_info: msgs.CAMERA_INFO,
        }
        missing = [topic for topic in expected if topic not in available]
        if missing:
            raise DataError(
                f"{self.path}: missing topic {', '.join(missing)}; {_describe(available)}"
            )
        has_ground_truth = self.topics.ground_truth in available
        if has_ground_truth:
            expected[self.topics.ground_truth] = msgs.ODOMETRY
        for topic, msgtype in expected.items():
            if available[topic] != msgtype:
                raise DataError(
                    f"{self.path}: topic {topic} has type {available[topic]}, expected {msgtype}"
                )
        return has_ground_truth

    def __iter__(self) -> Iterator[StereoFrame]:
        reader = self._open()
        try:
            yield from self._frames(reader)
        finally:
            reader.close()

    def _messages(self, reader: Reader, wanted: set[str]) -> Iterator[tuple[str, Any]]:
        store = msgs.typestore()
        connections = [conn for conn in reader.connections if conn.topic in wanted]
        stream = reader.messages(connections=connections)
        while True:
            try:
                item = next(stream, None)
                if item is None:
                    return
                connection, _, raw = item
                message = store.deserialize_cdr(raw, connection.msgtype)
            except DataError:
                raise
            except _DAMAGE as err:
                raise DataError(
                    f"{self.path}: damaged bag ({type(err).__name__}: {err})"
                ) from None
            yield connection.topic, message

    def _frames(self, reader: Reader) -> Iterator[StereoFrame]:
        has_ground_truth = self.has_ground_truth
        topics = self.topics
        wanted = {topics.left_image, topics.right_image, topics.left_info, topics.right_info}
        if has_ground_truth:
            wanted.add(topics.ground_truth)
        camera = _Camera()
        counts = _State()
        lefts: deque[tuple[int, Any]] = deque()
        rights: deque[tuple[int, Any]] = deque()
        odometry: deque[tuple[int, np.ndarray]] = deque()
        latest_odometry = -(2**63)
        for topic, message in self._messages(reader, wanted):
            if topic == topics.left_info:
                k, p = msgs.camera_info_matrices(message)
                camera.left_projection = p
                # Rectified images: the intrinsics are P's; K only if P was left empty.
                camera.intrinsics = p[:, :3].copy() if p[0, 0] > 0 else k
            elif topic == topics.right_info:
                _, camera.right_projection = msgs.camera_info_matrices(message)
            elif topic == topics.left_image:
                lefts.append((msgs.stamp_ns(message.header), message))
            elif topic == topics.right_image:
                rights.append((msgs.stamp_ns(message.header), message))
            else:
                latest_odometry = max(latest_odometry, msgs.stamp_ns(message.header))
                odometry.append((msgs.stamp_ns(message.header), msgs.odometry_to_pose(message)))
                if len(odometry) > MAX_ODOMETRY:
                    odometry.popleft()
            self._pair(lefts, rights, counts)
            yield from self._emit(camera, counts, odometry, has_ground_truth, latest_odometry)
        counts.dropped_left += len(lefts)
        counts.dropped_right += len(rights)
        yield from self._emit(camera, counts, odometry, has_ground_truth, None)
        if counts.pending:
            raise DataError(
                f"{self.path}: no CameraInfo on {topics.left_info} and {topics.right_info} "
                "for the images"
            )
        self._report(counts, has_ground_truth)

    def _pair(self, lefts: deque, rights: deque, counts: _State) -> None:
        while lefts and rights:
            left_stamp, right_stamp = lefts[0][0], rights[0][0]
            if abs(left_stamp - right_stamp) <= self.tolerance_ns:
                counts.pending.append((left_stamp, lefts.popleft()[1], rights.popleft()[1]))
            elif left_stamp < right_stamp:
                lefts.popleft()
                counts.dropped_left += 1
            else:
                rights.popleft()
                counts.dropped_right += 1
        for queue, attribute in ((lefts, "dropped_left"), (rights, "dropped_right")):
            while len(queue) > MAX_PENDING:
                queue.popleft()
                setattr(counts, attribute, getattr(counts, attribute) + 1)

    def _emit(
        self,
        camera: _Camera,
        counts: _State,
        odometry: deque,
        has_ground_truth: bool,
        latest_odometry: int | None,
    ) -> Iterator[StereoFrame]:
        """Yield waiting pairs whose camera model and ground truth are settled.

        ``latest_odometry`` is the newest odometry stamp so far, or ``None`` at the end of the
        bag; a pair waits until an odometry stamp beyond its tolerance window has been seen.
        """
        while counts.pending:
            stamp, left, right = counts.pending[0]
            if not camera.ready:
                if len(counts.pending) > MAX_PENDING:
                    raise DataError(
                        f"{self.path}: no CameraInfo on {self.topics.left_info} and "
                        f"{self.topics.right_info} within the first {MAX_PENDING} stereo pairs"
                    )
                return
            settled = (
                not has_ground_truth
                or latest_odometry is None
                or latest_odometry > stamp + self.tolerance_ns
                or len(counts.pending) > MAX_PENDING
            )
            if not settled:
                return
            counts.pending.popleft()
            while len(odometry) > 1 and odometry[1][0] <= stamp:
                odometry.popleft()
            gt_pose = None
            near = [
                item for item in list(odometry)[:2] if abs(item[0] - stamp) <= self.tolerance_ns
            ]
            if near:
                gt_pose = min(near, key=lambda item: abs(item[0] - stamp))[1].copy()
            elif has_ground_truth:
                counts.without_ground_truth += 1
            right_projection = camera.right_projection.copy()
            right_projection[0, 3] -= camera.left_projection[0, 3]
            baseline = baseline_from_projection(right_projection)
            if not baseline > 0:
                raise DataError(
                    f"{self.path}: {self.topics.right_info} gives baseline {baseline} m; its P "
                    "needs P[0,3] = -fx * baseline relative to the left camera"
                )
            yield StereoFrame(
                left=msgs.image_to_rgb(left, self.topics.left_image),
                right=msgs.image_to_rgb(right, self.topics.right_image),
                intrinsics=camera.intrinsics.copy(),
                baseline=baseline,
                stamp_ns=stamp,
                gt_pose=gt_pose,
                index=counts.frames,
            )
            counts.frames += 1

    def _report(self, counts: _State, has_ground_truth: bool) -> None:
        if counts.dropped_left or counts.dropped_right:
            LOG.warning(
                "%s: paired %d stereo frames, dropped %d left and %d right images without a "
                "partner within %.3f s",
                self.path,
                counts.frames,
                counts.dropped_left,
                counts.dropped_right,
                self.tolerance_ns / 1e9,
            )
        if has_ground_truth and counts.without_ground_truth:
            LOG.warning(
                "%s: %d of %d frames have no ground-truth pose on %s within %.3f s",
                self.path,
                counts.without_ground_truth,
                counts.frames,
                self.topics.ground_truth,
                self.tolerance_ns / 1e9,
            )
