"""Keyframe alignment: measure each frame against an older image while it still overlaps.

Why: a frame aligned to the frame before it adds that alignment's small error to the pose
chain every frame, so drift grows with the number of frames even when the camera barely
moves. Aligning against a keyframe, as DSO and SVO do, measures ``T_key_cur`` directly: the
errors of the frames since the keyframe do not add up, and a camera that waits adds none.
The keyframe is the image alone. The depth that carries the alignment is still the current
frame's (stereo measures it anew every frame), so nothing of the keyframe goes stale but
its appearance. A new keyframe is taken once the mean optical flow from the keyframe passes a
limit (DSO's criterion: beyond it occlusions and perspective change spoil the alignment), or
when the alignment against it fails and the odometer falls back to the previous frame.

Covariances follow the convention of :mod:`sganvo_ros.vo.covariance`. The pose's covariance
is composed from the keyframe's pose, not along every frame. The step
``T_prev_cur = T_key_prev^-1 T_key_cur`` carries the errors of both alignments against the
keyframe, the current frame's and the previous one's: each frame was aligned with its own
depth and its own image, so the two count as independent. Counting ``T_key_prev`` as known
made a creeping camera's steps about twice as sure as their errors
(``docs/odometer_accuracy.md``, "The step between two frames of one keyframe").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from sganvo_ros.geometry import backproject
from sganvo_ros.vo.covariance import skew

FLOW_STRIDE = 4  # the flow is averaged over every 4th pixel of every 4th row: plenty


@dataclass
class Keyframe:
    """The image the next frame is aligned against, and where the last tracked frame is."""

    image: torch.Tensor  # [1, 3, H, W] as the alignment saw it
    pose: np.ndarray  # [4, 4] T_odom_key
    pose_covariance: np.ndarray  # [6, 6] of ``pose``
    t_key_prev: torch.Tensor  # [4, 4] float64: the last tracked frame in the keyframe
    frames: int = 0  # frames tracked against this keyframe
    # the covariance terms (photometric, depth, offset; keyframe axes) of ``t_key_prev``'s
    # alignment: None while the last tracked frame is the keyframe itself, known exactly
    key_prev_terms: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @classmethod
    def at(cls, image: torch.Tensor, pose: np.ndarray, pose_covariance: np.ndarray) -> Keyframe:
        """Take a keyframe at the frame just tracked (so ``t_key_prev`` is the identity)."""
        eye = torch.eye(4, dtype=torch.float64, device=image.device)
        return cls(image, pose.copy(), pose_covariance.copy(), eye)


def mean_flow_px(
    depth: torch.Tensor, t_key_cur: torch.Tensor, intrinsics: torch.Tensor, max_depth_m: float
) -> float:
    """Mean pixel motion of the current frame's points when seen from the keyframe.

    ``depth`` ``[1, 1, H, W]`` metres (``inf`` or beyond ``max_depth_m``: left out, as in
    the alignment); ``t_key_cur`` ``[4, 4]``; ``intrinsics`` ``[3, 3]`` at ``depth``'s size.
    Points that land behind the keyframe count as infinite flow, and so does a frame with
    no usable point: both call for a new keyframe.
    """
    sampled = depth[..., ::FLOW_STRIDE, ::FLOW_STRIDE].double()
    k = intrinsics.double().clone()
    k[:2] /= FLOW_STRIDE  # the subsampled grid's intrinsics: its pixel (u, v) is (4u, 4v)
    usable = (sampled < max_depth_m).flatten()
    if not bool(usable.any()):
        return math.inf
    points = backproject(torch.where(sampled < max_depth_m, sampled, 1.0), k[None])[0]
    points = points[:, usable]
    pixels = (k @ points)[:2] / points[2:3]
    moved = k @ (t_key_cur[:3, :3].double() @ points + t_key_cur[:3, 3:].double())
    if not bool((moved[2] > 1e-3).all()):
        return math.inf
    flow = (moved[:2] / moved[2:3] - pixels).norm(dim=0) * FLOW_STRIDE
    return float(flow.mean())


def step_from_keyframe(
    covariance_key_cur: np.ndarray,
    t_key_cur: np.ndarray,
    covariance_key_prev: np.ndarray | None,
    t_key_prev: np.ndarray,
) -> np.ndarray:
    """Return the covariance of ``T_prev_cur = T_key_prev^-1 T_key_cur`` in the previous axes.

    ``covariance_key_cur`` and ``covariance_key_prev`` are the two alignments' covariances in
    the keyframe's axes, independent; None for the second: ``T_key_prev`` is exact (the
    previous frame is the keyframe). With ``R`` the rotation of ``T_key_prev``, ``d`` the
    step's translation in the keyframe's axes, a current error ``(dt, dphi)`` moves the step
    by ``R^T (dt, dphi)`` and a previous one by ``(-R^T dt + R^T [d]_x dphi, -R^T dphi)``.
    """
    rotation = np.asarray(t_key_prev, dtype=np.float64)[:3, :3].T
    current = np.zeros((6, 6))
    current[:3, :3] = current[3:, 3:] = rotation
    step = current @ covariance_key_cur @ current.T
    if covariance_key_prev is not None:
        translation = np.asarray(t_key_cur, dtype=np.float64)[:3, 3] - t_key_prev[:3, 3]
        previous = -current
        previous[:3, 3:] = rotation @ skew(translation)
        step = step + previous @ covariance_key_prev @ previous.T
    return 0.5 * (step + step.T)
