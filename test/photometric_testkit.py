"""Warping checks shared by the synthetic-world and augmentation tests.

Errors are mean absolute differences (RGB in [0, 1]) over the target pixels that project
inside the source image, have a depth, and are not hidden in the source view.
"""

import numpy as np
import torch

from sganvo_ros.geometry import backproject, inverse_warp, transform_points


def image_tensor(image: np.ndarray) -> torch.Tensor:
    """``HxWx3`` uint8 or float in [0, 1] -> ``[1, 3, H, W]`` float64."""
    scale = 255.0 if image.dtype == np.uint8 else 1.0
    return torch.from_numpy(np.ascontiguousarray(image).astype(np.float64) / scale).permute(
        2, 0, 1
    )[None]


def depth_tensor(depth: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(depth).astype(np.float64))[None, None]


def _mean_error(warped: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> float:
    assert mask.mean() > 0.5, "too few pixels to compare"
    error = (warped - target).abs().mean(dim=1, keepdim=True)
    return float((error * mask).sum() / mask.sum())


def stereo_error(left, right, left_depth, intrinsics: np.ndarray, baseline: float) -> float:
    """Error of the right image warped into the left view with the left depth."""
    k = torch.from_numpy(intrinsics)[None]
    right_from_left = torch.eye(4, dtype=torch.float64)[None]
    right_from_left[0, 0, 3] = -baseline
    warped, valid = inverse_warp(image_tensor(right), depth_tensor(left_depth), right_from_left, k)
    # Hidden in the right view: a pixel further right lands at or left of this one.
    disparity = np.where(
        left_depth > 0, intrinsics[0, 0] * baseline / np.maximum(left_depth, 1e-6), 0
    )
    landing = np.arange(left_depth.shape[1])[None, :] - disparity
    from_right = np.minimum.accumulate(landing[:, ::-1], axis=1)[:, ::-1]
    nearest_right = np.concatenate([from_right[:, 1:], np.full((len(landing), 1), np.inf)], 1)
    seen = (nearest_right > landing - 0.5) & (left_depth > 0)
    return _mean_error(warped, image_tensor(left), valid * torch.from_numpy(seen)[None, None])


def temporal_error(
    previous, current, previous_depth, current_depth, prev_from_cur, intrinsics
) -> float:
    """Error of the previous image warped into the current view with depth and pose."""
    k = torch.from_numpy(intrinsics)[None]
    pose = torch.from_numpy(np.asarray(prev_from_cur, dtype=np.float64))[None]
    depth = depth_tensor(current_depth)
    warped, valid = inverse_warp(image_tensor(previous), depth, pose, k)
    # Hidden in the previous view: its own depth there is nearer than the point.
    seen_depth, _ = inverse_warp(depth_tensor(previous_depth), depth, pose, k)
    z = transform_points(pose, backproject(depth, k))[:, 2].reshape(depth.shape)
    seen = ((seen_depth - z).abs() < 0.05 * z) & (depth > 0)
    return _mean_error(warped, image_tensor(current), valid * seen)
