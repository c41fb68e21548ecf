"""Training windows from stereo bags: N consecutive frames at network size, as tensors.

Frames stream from the bags one at a time; only the current window (and an optional shuffle
buffer) is held, so memory does not depend on the bags' length. Windows never span two bags,
a gap in time or a stamp that goes backwards, and never hold a frame whose geometry the
odometer refuses (a right image of another size than the left, unusable calibration): such
frames are skipped with a counted warning. Window ``k`` (counted over all bags in order) goes
to shard ``k mod (world_size * num_workers)``, so DDP ranks and DataLoader workers get disjoint
windows, and its augmentation is drawn from ``(seed, epoch, k)``, so it does not depend on the
split.

Each window is a dict of tensors:

* ``left``, ``right``: ``[N, 3, H, W]`` float32 RGB in [0, 1]
* ``intrinsics``: ``[3, 3]`` float32, fitted to the network size as the odometer's input is
* ``baseline``: float32 scalar, metres
* ``stamps``: ``[N]`` int64 nanoseconds; ``index``: ``[N]`` int64 frame numbers in the bag
* ``gt_pose``: ``[N, 4, 4]`` float64 ``T_world_cam`` (identity where unknown) and
  ``has_gt_pose``: bool scalar, true when every frame of the window has one
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import IterableDataset, get_worker_info

from sganvo_ros.data.augment import AugmentConfig, Window, augment_window
from sganvo_ros.data.bag_reader import DEFAULT_TOLERANCE_S, StereoBagReader
from sganvo_ros.data.counted_warning import CountedWarning
from sganvo_ros.data.errors import DataError
from sganvo_ros.data.frame import StereoFrame
from sganvo_ros.data.topics import StereoTopics
from sganvo_ros.plain_dict import from_plain_dict, to_plain_dict
from sganvo_ros.vo.network_input import InputFit, check_input_fit

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class WindowConfig:
    window: int = 3
    stride: int = 1
    width: int = 416
    height: int = 128
    tolerance_s: float = DEFAULT_TOLERANCE_S
    max_gap_s: float = 0.5
    shuffle_buffer: int = 0
    topics: StereoTopics = field(default_factory=StereoTopics)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    input_fit: str = "crop"  # as the odometer's: sganvo_ros.vo.network_input

    def __post_init__(self) -> None:
        check_input_fit(self.input_fit)
        if self.window < 1 or self.stride < 1:
            raise ValueError(f"window ({self.window}) and stride ({self.stride}) must be >= 1")
        if self.width < 8 or self.height < 8:
            raise ValueError(f"network size {self.width}x{self.height} is too small")
        if not 0 <= self.tolerance_s < math.inf:
            raise ValueError(f"tolerance_s must be a finite number >= 0, got {self.tolerance_s}")
        if not 0 < self.max_gap_s < math.inf:
            raise ValueError(f"max_gap_s must be a finite number > 0, got {self.max_gap_s}")

    def to_dict(self) -> dict[str, Any]:
        return to_plain_dict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> WindowConfig:
        return from_plain_dict(
            cls, values, nested={"topics": StereoTopics, "augment": AugmentConfig}
        )


def _size(image: np.ndarray) -> str:
    return f"{image.shape[1]}x{image.shape[0]}"


def unusable_geometry(frame: StereoFrame) -> str | None:
    """Say why the odometer would refuse ``frame``'s geometry; None when it is usable.

    A right image of another size than the left one would be stretched to the network size;
    intrinsics or a baseline that are not finite and positive give NaN losses.
    """
    if frame.right.shape != frame.left.shape:
        return f"its left image is {_size(frame.left)} and its right image {_size(frame.right)}"
    k = frame.intrinsics
    if not (np.isfinite(k).all() and k[0, 0] > 0 and k[1, 1] > 0):
        return f"its intrinsics are not finite with fx, fy > 0: {k.tolist()}"
    if not 0 < frame.baseline < math.inf:
        return f"its baseline {frame.baseline} m is not a finite number > 0"
    return None


def resize_frame(
    frame: StereoFrame, width: int, height: int, input_fit: str = "crop"
) -> tuple[np.ndarray, ...]:
    """Return ``(left, right, K)`` at ``width`` x ``height``, fitted as the odometer fits them.

    Unchanged when already that size. Training and inference must see the same pixels, so
    this is :class:`~sganvo_ros.vo.network_input.InputFit`, the odometer's own fit.
    """
    src_height, src_width = frame.left.shape[:2]
    if (src_width, src_height) == (width, height):
        return frame.left, frame.right, frame.intrinsics
    fit = InputFit.choose((src_width, src_height), (width, height), input_fit)
    return fit.image(frame.left), fit.image(frame.right), fit.intrinsics(frame.intrinsics)


class StereoWindowDataset(IterableDataset):
    """Stream training windows from one or many stereo bags."""

    def __init__(
        self,
        bags: str | Path | Sequence[str | Path],
        config: WindowConfig | None = None,
        seed: int = 0,
        rank: int = 0,
        world_size: int = 1,
    ) -> None:
        super().__init__()
        self.bags = [Path(bags)] if isinstance(bags, str | Path) else [Path(b) for b in bags]
        if not self.bags:
            raise DataError("no bags given")
        if not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} is not in 0..{world_size - 1}")
        self.config = config or WindowConfig()
        self.seed = seed
        self.rank = rank
        self.world_size = world_size
        self.epoch = 0
        for bag in self.bags:  # fail here, not in a worker, on a bad bag
            self._reader(bag)

    def set_epoch(self, epoch: int) -> None:
        """Reseed augmentation and shuffling for ``epoch`` (as ``DistributedSampler`` does)."""
        self.epoch = epoch

    def _reader(self, bag: Path) -> StereoBagReader:
        return StereoBagReader(bag, topics=self.config.topics, tolerance_s=self.config.tolerance_s)

    def _shard(self) -> tuple[int, int]:
        worker = get_worker_info()
        workers, worker_id = (worker.num_workers, worker.id) if worker else (1, 0)
        return self.rank * workers + worker_id, self.world_size * workers

    def _frame_windows(self, bag: Path) -> Iterator[list[StereoFrame]]:
        """Yield every window of consecutive frames of one bag (stride applied).

        The geometry ``sganvo-eval run`` refuses never enters a window: a frame of
        :func:`unusable_geometry` is skipped, and a stamp that does not follow the previous
        frame's starts a new run of windows, as a gap over ``max_gap_s`` does. Both are
        counted in throttled warnings.
        """
        size, stride = self.config.window, self.config.stride
        max_gap_ns = int(self.config.max_gap_s * 1e9)
        skipped = CountedWarning(LOG)
        backwards = CountedWarning(LOG)
        recent: deque[StereoFrame] = deque(maxlen=size)
        since_break = 0
        previous_ns: int | None = None
        for frame in self._reader(bag):
            problem = unusable_geometry(frame)
            if problem is not None:
                skipped(f"{bag}: skipped frame {frame.index} at {frame.stamp_ns} ns: {problem}")
                recent.clear()
                since_break = 0
                continue
            if previous_ns is not None and frame.stamp_ns <= previous_ns:
                backwards(
                    f"{bag}: frame {frame.index} at {frame.stamp_ns} ns does not follow the "
                    f"previous frame at {previous_ns} ns; windows start again from it"
                )
            if previous_ns is None or not 0 < frame.stamp_ns - previous_ns <= max_gap_ns:
                recent.clear()
                since_break = 0
            previous_ns = frame.stamp_ns
            recent.append(frame)
            since_break += 1
            if len(recent) == size and (since_break - size) % stride == 0:
                yield list(recent)

    def _sample(self, frames: list[StereoFrame], number: int) -> dict[str, torch.Tensor]:
        width, height = self.config.width, self.config.height
        fit = self.config.input_fit
        resized = [resize_frame(frame, width, height, fit) for frame in frames]
        poses = [frame.gt_pose for frame in frames]
        has_gt = all(pose is not None for pose in poses)
        window = Window(
            left=np.stack([r[0] for r in resized]).astype(np.float32) / 255.0,
            right=np.stack([r[1] for r in resized]).astype(np.float32) / 255.0,
            intrinsics=resized[0][2],
            baseline=frames[0].baseline,
            gt_pose=np.stack(poses) if has_gt else None,
        )
        rng = np.random.default_rng([self.seed, self.epoch, number])
        window = augment_window(window, self.config.augment, rng)
        gt_pose = window.gt_pose if has_gt else np.tile(np.eye(4), (len(frames), 1, 1))
        return {
            "left": torch.from_numpy(np.ascontiguousarray(window.left.transpose(0, 3, 1, 2))),
            "right": torch.from_numpy(np.ascontiguousarray(window.right.transpose(0, 3, 1, 2))),
            "intrinsics": torch.from_numpy(window.intrinsics.astype(np.float32)),
            "baseline": torch.tensor(window.baseline, dtype=torch.float32),
            "stamps": torch.tensor([f.stamp_ns for f in frames], dtype=torch.int64),
            "index": torch.tensor([f.index for f in frames], dtype=torch.int64),
            "gt_pose": torch.from_numpy(np.ascontiguousarray(gt_pose, dtype=np.float64)),
            "has_gt_pose": torch.tensor(has_gt),
        }

    def _own_samples(self) -> Iterator[dict[str, torch.Tensor]]:
        shard, shards = self._shard()
        order = list(range(len(self.bags)))
        if self.config.shuffle_buffer > 0:
            order = np.random.default_rng([self.seed, self.epoch]).permutation(order).tolist()
        number = 0
        for b in order:
            for frames in self._frame_windows(self.bags[b]):
                if number % shards == shard:
                    yield self._sample(frames, number)
                number += 1

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        capacity = self.config.shuffle_buffer
        if capacity <= 0:
            yield from self._own_samples()
            return
        rng = np.random.default_rng([self.seed, self.epoch, *self._shard()])
        buffer: list[dict[str, torch.Tensor]] = []
        for sample in self._own_samples():
            if len(buffer) < capacity:
                buffer.append(sample)
                continue
            pick = int(rng.integers(capacity))
            yield buffer[pick]
            buffer[pick] = sample
        rng.shuffle(buffer)
        yield from buffer
