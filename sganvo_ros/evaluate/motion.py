"""Does an estimate follow the motion frame by frame? Yaw correlation and speed error.

Drift metrics average over a whole trajectory, and a pose network whose output is a
constant step forward still scores a tolerable t_rel on a straight road: that hid a
collapsed network once. These metrics compare each frame's own motion with the truth's,
without alignment:

- ``yaw_correlation``: Pearson correlation, over frames, of the estimated and the true turn
  per frame (rotation about the camera's vertical axis, ``atan2(R[0, 2], R[2, 2])``). A
  constant estimate has no correlation: 0, never undefined. It is None only when the truth
  itself does not turn (a straight line gives nothing to follow).
- ``yaw_amplitude``: the spread of the estimated turns over the spread of the true ones
  (1 when the network turns as much as the camera did, 0 for a constant).
- ``yaw_rmse_deg``: the RMS difference of the turns per frame.
- ``speed_error_percent``: the mean absolute difference of the distances moved per frame,
  as a percentage of the mean true distance.

Only pairs of frames that are adjacent in the ground truth and both estimated count.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from sganvo_ros.evaluate.trajectory import MatchedTrajectory

T = TypeVar("T")

_FLAT = 1e-9  # a spread below this is no spread


def frame_yaw_deg(transforms: np.ndarray) -> np.ndarray:
    """Turn of each ``[..., 4, 4]`` motion about the camera's y axis (KITTI: down), degrees."""
    return np.degrees(np.arctan2(transforms[..., 0, 2], transforms[..., 2, 2]))


def join_fields(cls: type[T], parts: list[T]) -> T:
    """Return a ``cls`` whose every array field joins those of ``parts``, in order."""
    names = [field.name for field in dataclasses.fields(cls)]
    return cls(*(np.concatenate([getattr(p, name) for p in parts]) for name in names))


@dataclass
class MotionAgreement:
    """Per-frame turns and distances of an estimate and its ground truth."""

    est_yaw_deg: np.ndarray
    gt_yaw_deg: np.ndarray
    est_distance_m: np.ndarray
    gt_distance_m: np.ndarray

    @classmethod
    def pool(cls, parts: list[MotionAgreement]) -> MotionAgreement:
        """Join drives frame by frame, so every frame counts once."""
        return join_fields(cls, parts)

    @property
    def frames(self) -> int:
        return len(self.gt_yaw_deg)

    def yaw_correlation(self) -> float | None:
        if self.frames < 2 or np.std(self.gt_yaw_deg) < _FLAT:
            return None
        if np.std(self.est_yaw_deg) < _FLAT:
            return 0.0
        return float(np.corrcoef(self.est_yaw_deg, self.gt_yaw_deg)[0, 1])

    def to_dict(self) -> dict[str, float | int | None]:
        gt_spread = float(np.std(self.gt_yaw_deg)) if self.frames else 0.0
        mean_distance = float(np.mean(self.gt_distance_m)) if self.frames else 0.0
        speed_error = np.abs(self.est_distance_m - self.gt_distance_m)
        return {
            "frames": self.frames,
            "yaw_correlation": self.yaw_correlation(),
            "yaw_amplitude": (
                float(np.std(self.est_yaw_deg)) / gt_spread if gt_spread >= _FLAT else None
            ),
            "yaw_rmse_deg": (
                float(np.sqrt(np.mean((self.est_yaw_deg - self.gt_yaw_deg) ** 2)))
                if self.frames
                else None
            ),
            "speed_error_percent": (
                100.0 * float(np.mean(speed_error)) / mean_distance
                if mean_distance > _FLAT
                else None
            ),
        }


def motion_agreement(matched: MatchedTrajectory) -> MotionAgreement:
    """Compare the frame-to-frame motions of ``matched`` with its ground truth's."""
    frames = matched.gt_frames[matched.gt_index]
    adjacent = np.flatnonzero(np.diff(frames) == 1)
    gt = matched.gt_poses[matched.gt_index]
    est = matched.est_poses
    gt_step = np.linalg.inv(gt[adjacent]) @ gt[adjacent + 1]
    est_step = np.linalg.inv(est[adjacent]) @ est[adjacent + 1]
    return MotionAgreement(
        est_yaw_deg=frame_yaw_deg(est_step),
        gt_yaw_deg=frame_yaw_deg(gt_step),
        est_distance_m=np.linalg.norm(est_step[:, :3, 3], axis=1),
        gt_distance_m=np.linalg.norm(gt_step[:, :3, 3], axis=1),
    )
