"""SE(3) and pinhole-camera geometry shared by the network, the data tools and the odometer.

Conventions (``../shared/DESIGN.md``): poses are 4x4 ``T_a_b`` mapping points of frame ``b``
into frame ``a``; pose vectors are ``[tx, ty, tz, rx, ry, rz]`` with the rotation as an
axis-angle (so(3) exponential); cameras are optical (x right, y down, z forward).
Every function works on batched tensors (any leading dimensions) of float32 or float64.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F

_SMALL_ANGLE = 1e-4
_NEAR_PI = math.pi - 1e-3


def skew(v: torch.Tensor) -> torch.Tensor:
    """Return the cross-product matrix ``[v]x`` of ``v`` (``[..., 3]`` -> ``[..., 3, 3]``)."""
    x, y, z = v.unbind(-1)
    zero = torch.zeros_like(x)
    rows = (
        torch.stack([zero, -z, y], dim=-1),
        torch.stack([z, zero, -x], dim=-1),
        torch.stack([-y, x, zero], dim=-1),
    )
    return torch.stack(rows, dim=-2)


def so3_exp(rotvec: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula, with Taylor terms near zero so gradients stay finite."""
    theta_sq = (rotvec * rotvec).sum(-1, keepdim=True)
    theta = theta_sq.clamp_min(_SMALL_ANGLE**2).sqrt()
    small = theta_sq < _SMALL_ANGLE**2
    a = torch.where(small, 1.0 - theta_sq / 6.0, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta_sq / 24.0, (1.0 - torch.cos(theta)) / theta**2)
    k = skew(rotvec)
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device).expand_as(k)
    return eye + a[..., None] * k + b[..., None] * (k @ k)


def so3_log(rotation: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`so3_exp` for angles in ``[0, pi]``."""
    w = torch.stack(
        [
            rotation[..., 2, 1] - rotation[..., 1, 2],
            rotation[..., 0, 2] - rotation[..., 2, 0],
            rotation[..., 1, 0] - rotation[..., 0, 1],
        ],
        dim=-1,
    )
    trace = rotation[..., 0, 0] + rotation[..., 1, 1] + rotation[..., 2, 2]
    w_norm = w.norm(dim=-1)
    theta = torch.atan2(w_norm, trace - 1.0)
    factor = torch.where(
        theta < _SMALL_ANGLE, 0.5 + theta**2 / 12.0, theta / w_norm.clamp_min(1e-12)
    )
    generic = factor[..., None] * w
    # Near pi, sin(theta) vanishes: read the axis from the symmetric part (R + I) / 2 = n n^T.
    sym = 0.5 * (rotation + torch.eye(3, dtype=rotation.dtype, device=rotation.device))
    diag = torch.diagonal(sym, dim1=-2, dim2=-1)
    col = diag.argmax(-1)
    axis = torch.gather(sym, -1, col[..., None, None].expand(*sym.shape[:-1], 1)).squeeze(-1)
    axis = axis / axis.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    axis = torch.where((axis * w).sum(-1, keepdim=True) < 0, -axis, axis)
    near_pi = (theta > _NEAR_PI)[..., None]
    return torch.where(near_pi, theta[..., None] * axis, generic)


def pose_vec_to_mat(pose_vec: torch.Tensor) -> torch.Tensor:
    """``[..., 6]`` pose vector -> ``[..., 4, 4]`` transform (translation is not rotated)."""
    rotation = so3_exp(pose_vec[..., 3:])
    top = torch.cat([rotation, pose_vec[..., :3, None]], dim=-1)
    bottom = torch.zeros_like(top[..., :1, :])
    bottom[..., 0, 3] = 1.0
    return torch.cat([top, bottom], dim=-2)


def increment_to_mat(pose_vec: torch.Tensor | Sequence[float]) -> torch.Tensor:
    """:func:`pose_vec_to_mat` of one ``[6]`` vector, in Python floats: float64 ``[4, 4]``.

    The same Rodrigues formula, for the per-step increments of an alignment, where the
    batched form's dozen small tensor operations cost a hundred times as much.
    """
    tx, ty, tz, x, y, z = pose_vec.tolist() if isinstance(pose_vec, torch.Tensor) else pose_vec
    theta_sq = x * x + y * y + z * z
    if theta_sq < _SMALL_ANGLE**2:
        a, b = 1.0 - theta_sq / 6.0, 0.5 - theta_sq / 24.0
    else:
        theta = math.sqrt(theta_sq)
        a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / theta_sq
    xy, xz, yz = x * y, x * z, y * z
    return torch.tensor(
        [
            [1.0 - b * (y * y + z * z), b * xy - a * z, b * xz + a * y, tx],
            [b * xy + a * z, 1.0 - b * (x * x + z * z), b * yz - a * x, ty],
            [b * xz - a * y, b * yz + a * x, 1.0 - b * (x * x + y * y), tz],
            [0.0, 0.0, 0.0, 1.0],
        ],
        dtype=torch.float64,
    )


def rotation_log(rotation: Sequence[Sequence[float]]) -> list[float]:
    """:func:`so3_log` of one 3x3 rotation, in Python floats (float64).

    The same formulas, near pi included, for the odometer's once-a-frame conversions, where
    the batched form's small tensor operations cost a hundred times as much.
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = (list(map(float, r)) for r in rotation)
    w = [r21 - r12, r02 - r20, r10 - r01]
    w_norm = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    theta = math.atan2(w_norm, r00 + r11 + r22 - 1.0)
    if theta > _NEAR_PI:  # sin(theta) vanishes: the axis from (R + I) / 2 = n n^T
        sym = [[0.5 * (r00 + 1.0), 0.5 * r01, 0.5 * r02],
               [0.5 * r10, 0.5 * (r11 + 1.0), 0.5 * r12],
               [0.5 * r20, 0.5 * r21, 0.5 * (r22 + 1.0)]]  # fmt: skip
        col = max(range(3), key=lambda i: sym[i][i])
        axis = [sym[row][col] for row in range(3)]
        norm = max(math.sqrt(sum(a * a for a in axis)), 1e-12)
        sign = -1.0 if sum(a * b for a, b in zip(axis, w, strict=True)) < 0 else 1.0
        return [sign * theta * a / norm for a in axis]
    factor = 0.5 + theta**2 / 12.0 if theta < _SMALL_ANGLE else theta / max(w_norm, 1e-12)
    return [factor * c for c in w]


def rigid_float64(transform: torch.Tensor) -> np.ndarray:
    """Return a ``[4, 4]`` motion in float64, its rotation rebuilt exactly orthonormal.

    ``pose_vec_to_mat(mat_to_pose_vec(.))`` of one transform, in Python floats. A float32
    rotation is orthonormal to about 1e-7 only; chained over a drive the error grows, and a
    pose message's quaternion (always a rotation) no longer says what the matrix does.
    """
    matrix = transform.double().cpu().numpy()
    pose_vec = [*map(float, matrix[:3, 3]), *rotation_log(matrix[:3, :3])]
    return increment_to_mat(pose_vec).numpy()


def mat_to_pose_vec(transform: torch.Tensor) -> torch.Tensor:
    """``[..., 4, 4]`` transform -> ``[..., 6]`` pose vector."""
    return torch.cat([transform[..., :3, 3], so3_log(transform[..., :3, :3])], dim=-1)


def invert_pose(transform: torch.Tensor) -> torch.Tensor:
    """Closed-form inverse of a rigid transform: ``[R t] -> [R^T, -R^T t]``."""
    rot_t = transform[..., :3, :3].transpose(-1, -2)
    trans = -(rot_t @ transform[..., :3, 3:])
    out = transform.clone()
    out[..., :3, :3] = rot_t
    out[..., :3, 3:] = trans
    return out


def compose(t_a_b: torch.Tensor, t_b_c: torch.Tensor) -> torch.Tensor:
    """``T_a_c = T_a_b T_b_c``: named so that the frame chain reads left to right."""
    return t_a_b @ t_b_c


def scale_intrinsics(intrinsics: torch.Tensor, scale_x: float, scale_y: float) -> torch.Tensor:
    """Intrinsics after resizing the image by ``scale_x`` (width) and ``scale_y`` (height).

    ``fx`` and the skew scale with the width and ``fy`` with the height. The principal point
    moves as a pixel centre does: every resize of the project (``cv2.resize``, area pooling,
    ``F.interpolate`` without ``align_corners``) maps the centre ``u`` of a pixel to
    ``(u + 0.5) s - 0.5``, so ``c`` becomes ``c s + (s - 1) / 2``. Scaling ``c`` by ``s``
    alone puts the principal point ``(1 - s) / 2`` px off, which biased the odometer's steps
    long on every pyramid level above full size (``docs/odometer_accuracy.md``).
    """
    scale = torch.tensor(
        [[scale_x, scale_x, scale_x], [1.0, scale_y, scale_y], [1.0, 1.0, 1.0]],
        dtype=intrinsics.dtype,
        device=intrinsics.device,
    )
    shift = torch.zeros(3, 3, dtype=intrinsics.dtype, device=intrinsics.device)
    shift[0, 2], shift[1, 2] = (scale_x - 1.0) / 2, (scale_y - 1.0) / 2
    return intrinsics * scale + shift


def pixel_grid(height: int, width: int, like: torch.Tensor) -> torch.Tensor:
    """Homogeneous pixel coordinates ``[3, H*W]`` (u along the width, v along the height)."""
    v, u = torch.meshgrid(
        torch.arange(height, dtype=like.dtype, device=like.device),
        torch.arange(width, dtype=like.dtype, device=like.device),
        indexing="ij",
    )
    return torch.stack([u.reshape(-1), v.reshape(-1), torch.ones_like(u).reshape(-1)], dim=0)


def backproject(depth: torch.Tensor, intrinsics: torch.Tensor) -> torch.Tensor:
    """Depth ``[B, 1, H, W]`` -> camera points ``[B, 3, H*W]``: ``X = d K^-1 p``."""
    batch, _, height, width = depth.shape
    rays = torch.linalg.inv(intrinsics) @ pixel_grid(height, width, depth)
    return rays * depth.reshape(batch, 1, height * width)


def project(
    points: torch.Tensor, intrinsics: torch.Tensor, min_depth: float = 1e-3
) -> tuple[torch.Tensor, torch.Tensor]:
    """Camera points ``[B, 3, N]`` -> pixels ``[B, 2, N]`` and a mask of points in front."""
    image_points = intrinsics @ points
    z = image_points[:, 2:3]
    in_front = z > min_depth
    pixels = image_points[:, :2] / z.clamp_min(min_depth)
    return pixels, in_front


def transform_points(transform: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Apply ``[B, 4, 4]`` to points ``[B, 3, N]``."""
    return transform[:, :3, :3] @ points + transform[:, :3, 3:]


def inverse_warp(
    source: torch.Tensor,
    target_depth: torch.Tensor,
    t_source_target: torch.Tensor,
    intrinsics: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Render the target view from ``source`` by bilinear sampling.

    Each target pixel ``p`` with depth ``d(p)`` lands at ``p' = K T_source_target d(p) K^-1 p``
    in the source image, which is sampled there. Returns the warped image ``[B, C, H, W]`` and a
    float validity mask ``[B, 1, H, W]``: 1 where ``p'`` lies inside the source image and in
    front of its camera.
    """
    points = transform_points(t_source_target, backproject(target_depth, intrinsics))
    return sample_projected(source, points, intrinsics)


def sample_projected(
    source: torch.Tensor, points: torch.Tensor, intrinsics: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Sample ``source`` where points ``[B, 3, H*W]`` of its camera project (see inverse_warp).

    Split out so a caller that has the points already, in the source camera, samples
    without back-projecting again.
    """
    batch, _, height, width = source.shape
    pixels, in_front = project(points, intrinsics)
    u = pixels[:, 0].reshape(batch, height, width)
    v = pixels[:, 1].reshape(batch, height, width)
    grid = torch.stack([2.0 * u / (width - 1) - 1.0, 2.0 * v / (height - 1) - 1.0], dim=-1)
    warped = F.grid_sample(
        source, grid, mode="bilinear", padding_mode="border", align_corners=True
    )
    tol = 1e-3  # pixels: round-off at the image border must not invalidate a pixel
    inside = (u > -tol) & (u < width - 1 + tol) & (v > -tol) & (v < height - 1 + tol)
    valid = inside & in_front.reshape(batch, height, width)
    return warped, valid.unsqueeze(1).to(source.dtype)


def disparity_to_depth(
    disparity_px: torch.Tensor,
    fx: torch.Tensor | float,
    baseline: torch.Tensor | float,
    min_disparity: float = 1e-3,
) -> torch.Tensor:
    """``depth = fx * b / disparity``, disparity in pixels, clamped away from zero."""
    return fx * baseline / disparity_px.clamp_min(min_disparity)


def depth_to_disparity(
    depth: torch.Tensor,
    fx: torch.Tensor | float,
    baseline: torch.Tensor | float,
    min_depth: float = 1e-3,
) -> torch.Tensor:
    """``disparity = fx * b / depth`` in pixels, the inverse of :func:`disparity_to_depth`."""
    return fx * baseline / depth.clamp_min(min_depth)
