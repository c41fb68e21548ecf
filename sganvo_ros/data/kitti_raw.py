"""KITTI raw drives, ``DATE/DATE_drive_XXXX_sync``: rectified stereo, real stamps, OXTS poses.

A drive folder holds ``image_0X/data/NNNNNNNNNN.png`` with ``image_0X/timestamps.txt``
(``2011-09-26 13:02:25.964389445``, read as UTC: KITTI gives no zone) for the gray cameras 0
and 1 and the colour cameras 2 and 3, and ``oxts/data/NNNNNNNNNN.txt`` where the drive has
GPS/IMU. The calibration files lie in the date folder above (or in the drive folder). The
``_sync`` drives number images and OXTS packets alike, so a frame's packet is the file of its
number, and both cameras of a frame take the left camera's stamp (they are triggered together).

The ground truth is the left camera's pose in the first frame's left camera (KITTI odometry's
convention): OXTS poses through ``calib_velo_to_cam.txt`` and ``calib_imu_to_velo.txt``.
Without OXTS, or without those two files, the drive has no ground truth (logged).
"""

from __future__ import annotations

import logging
import re
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from sganvo_ros.data.camera_pair import choose_cameras
from sganvo_ros.data.errors import DataError
from sganvo_ros.data.frame import StereoFrame
from sganvo_ros.data.kitti import pair_pngs, read_rgb, read_text
from sganvo_ros.data.kitti_raw_calibration import read_cam_to_cam
from sganvo_ros.data.oxts import imu_poses, read_oxts_packet

LOG = logging.getLogger(__name__)

CAM_TO_CAM = "calib_cam_to_cam.txt"
VELO_TO_CAM = "calib_velo_to_cam.txt"
IMU_TO_VELO = "calib_imu_to_velo.txt"
TIMESTAMP = re.compile(r"(\d{4})-(\d{2})-(\d{2}) (\d{2}):(\d{2}):(\d{2})(?:\.(\d{1,9}))?")


def is_raw_drive(path: Path) -> bool:
    """Tell whether ``path`` is a KITTI raw drive: it holds ``image_0X/data/`` for a camera X."""
    return any((path / f"image_{n:02d}" / "data").is_dir() for n in range(4))


def parse_timestamp(text: str) -> int:
    """Nanoseconds since the epoch (UTC) of ``YYYY-MM-DD HH:MM:SS[.fraction]``."""
    match = TIMESTAMP.fullmatch(text.strip())
    if match is None:
        raise ValueError(f"not a 'YYYY-MM-DD HH:MM:SS.fraction' time: {text.strip()!r}")
    *fields, fraction = match.groups()
    moment = datetime(*(int(f) for f in fields), tzinfo=UTC)
    return int(moment.timestamp()) * 1_000_000_000 + int((fraction or "0").ljust(9, "0"))


def read_timestamps(path: Path) -> np.ndarray:
    """Read a camera's ``timestamps.txt``: int64 nanoseconds, one a line, increasing."""
    if not path.is_file():
        raise DataError(f"{path.parent}: camera folder has no timestamps.txt")
    stamps: list[int] = []
    for number, line in enumerate(read_text(path).splitlines(), start=1):
        if not line.strip():
            continue
        try:
            stamp = parse_timestamp(line)
        except ValueError as err:
            raise DataError(f"{path}:{number}: {err}") from None
        if stamps and stamp <= stamps[-1]:
            raise DataError(
                f"{path}:{number}: {line.strip()} does not follow the previous time; "
                "times must increase"
            )
        stamps.append(stamp)
    return np.array(stamps, dtype=np.int64)


def _calibration_file(folder: Path, name: str) -> Path | None:
    """``name`` in the drive folder, else in its date folder; None where neither has it."""
    for candidate in (folder / name, folder.parent / name):
        if candidate.is_file():
            return candidate
    return None


class KittiRawDrive:
    """One ``_sync`` drive of KITTI raw, read lazily frame by frame, like ``KittiSequence``."""

    def __init__(self, folder: str | Path, cameras: str = "auto") -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise DataError(f"{self.folder}: no such KITTI raw drive folder")
        self.cameras = choose_cameras(
            cameras,
            lambda pair: all(
                (self.folder / f"image_{n:02d}" / "data").is_dir() for n in (pair.left, pair.right)
            ),
            str(self.folder),
        )
        cam_to_cam = _calibration_file(self.folder, CAM_TO_CAM)
        if cam_to_cam is None:
            raise DataError(f"{self.folder}: no {CAM_TO_CAM} here or in {self.folder.parent}")
        self.calibration = read_cam_to_cam(cam_to_cam, self.cameras)
        left_name = f"image_{self.cameras.left:02d}"
        self._left, self._right = pair_pngs(
            self.folder, f"{left_name}/data", f"image_{self.cameras.right:02d}/data"
        )
        self.numbers = sorted(set(self._left) & set(self._right))
        timestamps = self.folder / left_name / "timestamps.txt"
        self.stamps_ns = read_timestamps(timestamps)
        if self.numbers[-1] >= len(self.stamps_ns):
            raise DataError(
                f"{timestamps}: {len(self.stamps_ns)} times, "
                f"but images go up to {self.numbers[-1]:010d}"
            )
        self.poses = self._read_poses()

    def _read_poses(self) -> np.ndarray | None:
        oxts = self.folder / "oxts" / "data"
        if not oxts.is_dir():
            LOG.info("%s: no oxts/data/, so no ground truth", self.folder)
            return None
        extrinsics = [_calibration_file(self.folder, name) for name in (VELO_TO_CAM, IMU_TO_VELO)]
        if None in extrinsics:
            LOG.warning(
                "%s: no ground truth: the OXTS poses need %s and %s to become camera poses",
                self.folder,
                VELO_TO_CAM,
                IMU_TO_VELO,
            )
            return None
        packets = []
        for number in self.numbers:
            path = oxts / f"{number:010d}.txt"
            if not path.is_file():
                raise DataError(f"{path}: no OXTS packet for frame {number:010d}")
            packets.append(read_oxts_packet(path))
        imu_to_camera = np.linalg.inv(self.calibration.imu_in_camera(*extrinsics))
        world_camera = imu_poses(np.stack(packets)) @ imu_to_camera
        return np.linalg.inv(world_camera[0]) @ world_camera

    def __len__(self) -> int:
        return len(self.numbers)

    def _image(self, path: Path) -> np.ndarray:
        """Read an image and refuse one whose size is not the calibration's ``S_rect``."""
        image = read_rgb(path)
        width, height = self.calibration.size
        if image.shape[:2] != (height, width):
            raise DataError(
                f"{path}: {image.shape[1]}x{image.shape[0]} pixels, but "
                f"{self.calibration.path.name}:{self.calibration.size_line} "
                f"{self.calibration.size_key} is {width}x{height}"
            )
        return image

    def frame(self, position: int) -> StereoFrame:
        number = self.numbers[position]
        return StereoFrame(
            left=self._image(self._left[number]),
            right=self._image(self._right[number]),
            intrinsics=self.calibration.stereo.left_intrinsics,
            baseline=self.calibration.stereo.baseline,
            stamp_ns=int(self.stamps_ns[number]),
            gt_pose=None if self.poses is None else self.poses[position].copy(),
            index=number,
        )

    def frames(self) -> Iterator[StereoFrame]:
        for position in range(len(self)):
            yield self.frame(position)
