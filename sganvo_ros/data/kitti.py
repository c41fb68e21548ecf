"""KITTI odometry folders: ``sequences/XX/{image_2,image_3,calib.txt,times.txt}`` and poses.

The colour pair (``image_2``/``image_3``, P2/P3) or the grayscale one (``image_0``/``image_1``,
P0/P1, the 22 GB download most VO users have); ``auto`` takes colour where it exists.
``poses/XX.txt`` is optional (sequences 11-21 have none) and so is ``depth_2/`` (only the
synthetic drives carry it). Left and right images are paired by file number; a number present
on one side only is dropped and counted in the log. What no rig can have is refused as it is
read, naming the file and line: a ``calib.txt`` value that is not finite, a focal length that
is not positive or a baseline that is not, a time that is not finite or does not increase,
and an image whose size differs from the sequence's.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from sganvo_ros.data.camera_pair import COLOR, CameraPair, choose_cameras
from sganvo_ros.data.depth_png import read_depth_png
from sganvo_ros.data.errors import DataError
from sganvo_ros.data.frame import StereoFrame
from sganvo_ros.pose_file import PoseFileError, read_poses

LOG = logging.getLogger(__name__)

CALIB_KEYS = ("P0", "P1", "P2", "P3", "Tr")


def baseline_from_projection(right_projection: np.ndarray) -> float:
    """Stereo baseline in metres from the right camera's rectified ``P``: ``-P[0,3] / P[0,0]``.

    ``P[0,3]`` is taken relative to the left camera, as in ROS ``CameraInfo`` (KITTI's P3 minus
    P2). The bag reader and the KITTI reader both go through here, so a KITTI folder and the
    bag made from it give bit-identical baselines.
    """
    return float(-right_projection[0, 3] / right_projection[0, 0])


@dataclass(frozen=True)
class KittiCalibration:
    """A rectified stereo pair's ``P`` matrices (P2/P3 or P0/P1), both relative to camera 0."""

    p_left: np.ndarray
    p_right: np.ndarray

    @property
    def left_intrinsics(self) -> np.ndarray:
        return self.p_left[:, :3].copy()

    @property
    def right_intrinsics(self) -> np.ndarray:
        return self.p_right[:, :3].copy()

    @property
    def right_projection(self) -> np.ndarray:
        """The right camera's ``P`` in the ROS form ``[K3 | (Tx, 0, 0)]``, relative to the left."""
        projection = np.hstack([self.right_intrinsics, np.zeros((3, 1))])
        projection[0, 3] = self.p_right[0, 3] - self.p_left[0, 3]
        return projection

    @property
    def baseline(self) -> float:
        return baseline_from_projection(self.right_projection)


def read_text(path: Path) -> str:
    """Return a small input file's text; unreadable or non-UTF-8 bytes raise a DataError."""
    try:
        return path.read_bytes().decode("utf-8")
    except OSError as err:
        raise DataError(f"{path}: cannot read ({err.strerror})") from None
    except UnicodeDecodeError as err:
        raise DataError(f"{path}: not UTF-8 text (byte {err.start})") from None


def check_projection(path: Path, number: int, key: str, matrix: np.ndarray) -> None:
    """Refuse a ``P`` no camera has: zero or negative focal lengths."""
    if not (matrix[0, 0] > 0 and matrix[1, 1] > 0):
        raise DataError(
            f"{path}:{number}: {key} has fx = {matrix[0, 0]:g} and fy = {matrix[1, 1]:g}; "
            "both must be > 0"
        )


def stereo_calibration(
    path: Path, matrices: dict[str, np.ndarray], lines: dict[str, int], keys: tuple[str, str]
) -> KittiCalibration:
    """Return the pair ``keys`` (left, right) of a parsed calibration; refuse a bad baseline."""
    left_key, right_key = keys
    missing = [key for key in keys if key not in matrices]
    if missing:
        raise DataError(f"{path}: missing {', '.join(missing)}")
    calibration = KittiCalibration(p_left=matrices[left_key], p_right=matrices[right_key])
    if not calibration.baseline > 0:
        raise DataError(
            f"{path}:{lines[right_key]}: {right_key} gives a stereo baseline of "
            f"{calibration.baseline:g} m; it needs {right_key}[0,3] - {left_key}[0,3] = "
            "-fx * baseline < 0 (the right camera right of the left)"
        )
    return calibration


def read_calibration(path: Path, cameras: CameraPair = COLOR) -> KittiCalibration:
    """Parse ``calib.txt``; only the pair's P (P2/P3 or P0/P1) is required, all must be usable.

    Each line is ``KEY: 12 finite numbers``; every ``P`` needs positive focal lengths, and
    the right camera must sit to the right of the left (a positive baseline). Errors name the
    file and line.
    """
    if not path.is_file():
        raise DataError(f"{path.parent}: KITTI sequence folder has no calib.txt")
    matrices: dict[str, np.ndarray] = {}
    lines: dict[str, int] = {}
    for number, line in enumerate(read_text(path).splitlines(), start=1):
        if not line.strip():
            continue
        key, _, rest = line.partition(":")
        key = key.strip()
        try:
            values = np.array([float(v) for v in rest.split()], dtype=np.float64)
        except ValueError:
            raise DataError(f"{path}:{number}: not a number in {line.strip()!r}") from None
        if values.size != 12:
            raise DataError(f"{path}:{number}: {key} has {values.size} numbers, not 12")
        if not np.isfinite(values).all():
            raise DataError(f"{path}:{number}: {key} has a value that is not finite")
        matrix = values.reshape(3, 4)
        if key.startswith("P"):
            check_projection(path, number, key, matrix)
        matrices[key] = matrix
        lines[key] = number
    return stereo_calibration(path, matrices, lines, (f"P{cameras.left}", f"P{cameras.right}"))


def write_calibration(path: Path, matrices: dict[str, np.ndarray]) -> None:
    """Write ``calib.txt`` lines ``KEY: 12 numbers`` in KITTI's order."""
    lines = []
    for key in CALIB_KEYS:
        numbers = " ".join(f"{v:.12e}" for v in np.asarray(matrices[key]).reshape(-1))
        lines.append(f"{key}: {numbers}")
    path.write_text("\n".join(lines) + "\n")


def read_rgb(path: Path) -> np.ndarray:
    """Read an 8-bit PNG as ``HxWx3`` RGB (grey is repeated to 3 channels)."""
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise DataError(f"{path}: cannot read image")
    if raw.dtype != np.uint8:
        raise DataError(f"{path}: expected an 8-bit image, got {raw.dtype}")
    if raw.ndim == 2:
        return np.repeat(raw[:, :, None], 3, axis=2)
    if raw.shape[2] == 4:
        return cv2.cvtColor(raw, cv2.COLOR_BGRA2RGB)
    return cv2.cvtColor(raw, cv2.COLOR_BGR2RGB)


def write_rgb(path: Path, image: np.ndarray) -> None:
    if not cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
        raise DataError(f"{path}: cannot write image")


def read_times(path: Path) -> np.ndarray:
    """Read ``times.txt``: seconds, one a line, finite, non-negative and increasing."""
    if not path.is_file():
        raise DataError(f"{path.parent}: KITTI sequence folder has no times.txt")
    times: list[float] = []
    for number, line in enumerate(read_text(path).splitlines(), start=1):
        if not line.strip():
            continue
        try:
            seconds = float(line)
        except ValueError:
            raise DataError(
                f"{path}:{number}: not a time in {line.strip()!r} (seconds, one a line)"
            ) from None
        if not 0 <= seconds < math.inf:
            raise DataError(f"{path}:{number}: time {seconds} s is not a finite time >= 0")
        if times and seconds <= times[-1]:
            raise DataError(
                f"{path}:{number}: time {seconds} s does not follow the previous {times[-1]} s; "
                "times must increase"
            )
        times.append(seconds)
    return np.array(times, dtype=np.float64)


def seconds_to_ns(seconds: float) -> int:
    return int(round(float(seconds) * 1e9))


def _numbered_pngs(folder: Path) -> dict[int, Path]:
    if not folder.is_dir():
        raise DataError(f"{folder}: missing image folder")
    files = {}
    for path in folder.glob("*.png"):
        if path.stem.isdigit():
            files[int(path.stem)] = path
    return files


def pair_pngs(
    where: Path, left_folder: str, right_folder: str
) -> tuple[dict[int, Path], dict[int, Path]]:
    """Return the numbered PNGs of two folders under ``where``; unpaired numbers are logged."""
    left, right = _numbered_pngs(where / left_folder), _numbered_pngs(where / right_folder)
    common = set(left) & set(right)
    dropped_left, dropped_right = len(left) - len(common), len(right) - len(common)
    if dropped_left or dropped_right:
        LOG.warning(
            "%s: dropped %d left and %d right images without a partner",
            where,
            dropped_left,
            dropped_right,
        )
    if not common:
        raise DataError(f"{where}: no stereo pairs in {left_folder}/ and {right_folder}/")
    return left, right


class KittiSequence:
    """One sequence of a KITTI odometry root, read lazily frame by frame.

    ``cameras`` is ``auto``, ``color`` or ``gray`` (see :mod:`sganvo_ros.data.camera_pair`);
    gray images come out as RGB with three equal channels, the network's input.
    """

    def __init__(self, root: str | Path, sequence: str, cameras: str = "auto") -> None:
        self.root = Path(root)
        self.sequence = sequence
        self.folder = self.root / "sequences" / sequence
        if not self.folder.is_dir():
            raise DataError(f"{self.folder}: no such KITTI sequence folder")
        self.cameras = choose_cameras(
            cameras,
            lambda pair: all(
                (self.folder / f"image_{n}").is_dir() for n in (pair.left, pair.right)
            ),
            str(self.folder),
        )
        self.calibration = read_calibration(self.folder / "calib.txt", self.cameras)
        self.times = read_times(self.folder / "times.txt")
        left, right = pair_pngs(
            self.folder, f"image_{self.cameras.left}", f"image_{self.cameras.right}"
        )
        self.numbers = sorted(set(left) & set(right))
        self._left = left
        self._right = right
        self._first_image: tuple[Path, tuple[int, int]] | None = None
        if self.numbers[-1] >= len(self.times):
            raise DataError(
                f"{self.folder / 'times.txt'}: {len(self.times)} times, "
                f"but images go up to {self.numbers[-1]:06d}"
            )
        self.poses = self._read_poses()

    def _read_poses(self) -> np.ndarray | None:
        path = self.root / "poses" / f"{self.sequence}.txt"
        if not path.is_file():
            return None
        try:
            frames, poses = read_poses(path)
        except PoseFileError as err:
            raise DataError(str(err)) from None
        by_frame = dict(zip(frames.tolist(), poses, strict=True))
        missing = [n for n in self.numbers if n not in by_frame]
        if missing:
            raise DataError(f"{path}: no pose for frame {missing[0]} ({len(missing)} missing)")
        return np.stack([by_frame[n] for n in self.numbers])

    def __len__(self) -> int:
        return len(self.numbers)

    def depth(self, position: int) -> np.ndarray | None:
        """Ground-truth left depth (metres, 0 = none) of a frame, if ``depth_2/`` has it.

        ``depth_2/`` is camera 2's, so the gray pair has none.
        """
        if self.cameras is not COLOR:
            return None
        path = self.folder / "depth_2" / f"{self.numbers[position]:06d}.png"
        return read_depth_png(path) if path.is_file() else None

    def _check_size(self, path: Path, image: np.ndarray) -> None:
        """Refuse an image whose size is not the sequence's (the first image read)."""
        if self._first_image is None:
            self._first_image = (path, image.shape[:2])
            return
        first, (height, width) = self._first_image
        if image.shape[:2] != (height, width):
            raise DataError(
                f"{path}: {image.shape[1]}x{image.shape[0]} pixels, but "
                f"{first.parent.name}/{first.name} has "
                f"{width}x{height}; all images of a sequence must have one size"
            )

    def frame(self, position: int) -> StereoFrame:
        number = self.numbers[position]
        left, right = read_rgb(self._left[number]), read_rgb(self._right[number])
        self._check_size(self._left[number], left)
        self._check_size(self._right[number], right)
        return StereoFrame(
            left=left,
            right=right,
            intrinsics=self.calibration.left_intrinsics,
            baseline=self.calibration.baseline,
            stamp_ns=seconds_to_ns(self.times[number]),
            gt_pose=None if self.poses is None else self.poses[position].copy(),
            index=number,
        )

    def frames(self) -> Iterator[StereoFrame]:
        for position in range(len(self)):
            yield self.frame(position)
