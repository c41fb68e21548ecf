"""Does the pose network read the motion, or the scene? Each image pair forward and backward.

A network can score a good yaw correlation without measuring any motion: on real roads the
turn can be guessed from one image (where the road bends), and a guess from appearance
follows the truth wherever the road predicts the drive. Played backwards, a pair of images
is the inverse motion: a network that reads the motion turns the other way, one that reads
the scene gives the same turn again. For each adjacent pair ``(I_{t-1}, I_t)`` this runs
the odometer from a fresh state on the pair and on the pair swapped, and splits its turns
``f`` (forward) and ``b`` (backward) into

- the motion part ``(f - b) / 2``, which flips with time, and
- the appearance part ``(f + b) / 2``, which does not.

Figures (``to_dict``):

- ``reversal_correlation``: corr(f, -b), 1 for a network that reads the motion, -1 for one
  that reads the scene alone;
- ``motion_yaw_correlation``: corr of the motion part with the true turn;
- ``appearance_share``: the spread of the appearance part over that of ``f`` (0 to 1 for a
  motion reader, about 1 for a scene reader);
- ``forward_m`` / ``reversed_forward_m``: the mean step along the optical axis, forward and
  backward (the second is negative for a network that sees which way it moves).

Version 2.2 of the shipped model scores a reversal correlation of -0.98 on the model card's
t10b drive: its turns were read from the scene (``docs/model.md``, "The appearance
shortcut").
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from sganvo_ros.evaluate.motion import frame_yaw_deg, join_fields

if TYPE_CHECKING:  # torch, needed only by the caller's odometer
    from sganvo_ros.vo.odometer import Odometer

_FLAT = 1e-9


class _Frame(Protocol):
    left: np.ndarray
    intrinsics: np.ndarray
    stamp_ns: int
    baseline: float


@dataclass
class ReversalAgreement:
    """The turns (degrees) and forward steps (metres) of each pair, both ways, and the truth."""

    forward_yaw_deg: np.ndarray
    backward_yaw_deg: np.ndarray
    gt_yaw_deg: np.ndarray
    forward_m: np.ndarray
    backward_m: np.ndarray

    @classmethod
    def pool(cls, parts: list[ReversalAgreement]) -> ReversalAgreement:
        """Join drives pair by pair, so every pair counts once."""
        return join_fields(cls, parts)

    def to_dict(self) -> dict[str, float | int | None]:
        f, b, gt = self.forward_yaw_deg, self.backward_yaw_deg, self.gt_yaw_deg
        motion, appearance = (f - b) / 2, (f + b) / 2
        return {
            "pairs": len(gt),
            "reversal_correlation": _correlation(f, -b),
            "motion_yaw_correlation": _correlation(motion, gt),
            "appearance_share": (
                float(np.std(appearance) / np.std(f)) if len(f) > 1 and np.std(f) > _FLAT else None
            ),
            "forward_m": float(np.mean(self.forward_m)) if len(gt) else None,
            "reversed_forward_m": float(np.mean(self.backward_m)) if len(gt) else None,
        }


def _correlation(a: np.ndarray, b: np.ndarray) -> float | None:
    """Pearson correlation; 0 when either side is constant, None with under two samples."""
    if len(a) < 2:
        return None
    if np.std(a) < _FLAT or np.std(b) < _FLAT:
        return 0.0
    return float(np.corrcoef(a, b)[0, 1])


def _pair_motion(
    odometer: Odometer, first: _Frame, second: _Frame, stamps: tuple[int, int]
) -> np.ndarray:
    """Return the odometer's motion from ``first`` to ``second``, from a fresh state."""
    odometer.reset()
    start = odometer.step(first.left, None, first.intrinsics, stamps[0], first.baseline)
    end = odometer.step(second.left, None, second.intrinsics, stamps[1], second.baseline)
    return np.linalg.inv(start.t_odom_cam) @ end.t_odom_cam


def reversal_agreement(
    odometer: Odometer, frames: list[_Frame], gt_poses: np.ndarray, every: int = 1
) -> ReversalAgreement:
    """Run every ``every``-th adjacent pair of ``frames`` forward and backward.

    ``gt_poses``: ``T_world_cam`` of each frame. The odometer is reset before each pair, so
    the figures are those of the network on two images (with its refinement off, the
    paper's method; with it on, the odometer's).
    """
    if len(frames) < 2:
        raise ValueError(f"reversal_agreement needs at least two frames, got {len(frames)}")
    pairs = (
        (frames[i - 1], frames[i], np.linalg.inv(gt_poses[i - 1]) @ gt_poses[i])
        for i in range(1, len(frames), every)
    )
    return reversal_of_pairs(odometer, pairs)


def reversal_of_pairs(
    odometer: Odometer, pairs: Iterable[tuple[_Frame, _Frame, np.ndarray]]
) -> ReversalAgreement:
    """Run each ``(previous, current, true T_prev_cur)`` forward and backward (a stream)."""
    forward, backward, truth = [], [], []
    for previous, current, true_motion in pairs:
        stamps = (previous.stamp_ns, current.stamp_ns)
        forward.append(_pair_motion(odometer, previous, current, stamps))
        backward.append(_pair_motion(odometer, current, previous, stamps))
        truth.append(true_motion)
    if not truth:
        raise ValueError("reversal_of_pairs: no pair to run")
    forward_steps, backward_steps = np.array(forward), np.array(backward)
    return ReversalAgreement(
        forward_yaw_deg=frame_yaw_deg(forward_steps),
        backward_yaw_deg=frame_yaw_deg(backward_steps),
        gt_yaw_deg=frame_yaw_deg(np.array(truth)),
        forward_m=forward_steps[:, 2, 3],
        backward_m=backward_steps[:, 2, 3],
    )
