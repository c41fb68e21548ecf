"""Geometry against closed forms: warps, homographies and SE(3) round trips."""

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from sganvo_ros import geometry

torch.manual_seed(0)


def _intrinsics(batch: int = 1, dtype=torch.float64) -> torch.Tensor:
    k = torch.tensor([[120.0, 0.0, 63.5], [0.0, 110.0, 31.5], [0.0, 0.0, 1.0]], dtype=dtype)
    return k.expand(batch, 3, 3).clone()


def _texture(height: int, width: int, dtype=torch.float64) -> torch.Tensor:
    """Make a smooth texture, so bilinear sampling is nearly exact at sub-pixel shifts."""
    v, u = torch.meshgrid(
        torch.arange(height, dtype=dtype), torch.arange(width, dtype=dtype), indexing="ij"
    )
    img = torch.stack(
        [
            0.5 + 0.4 * torch.sin(u / 5.0) * torch.cos(v / 7.0),
            0.5 + 0.4 * torch.cos(u / 9.0 + v / 4.0),
            0.5 + 0.4 * torch.sin((u + v) / 6.0),
        ]
    )
    return img[None]


def test_exp_log_round_trip():
    rotvec = torch.randn(500, 3, dtype=torch.float64)
    rotvec = (
        rotvec / rotvec.norm(dim=-1, keepdim=True) * torch.rand(500, 1, dtype=torch.float64) * 3.1
    )
    rotvec[0] = 0.0
    rotvec[1] = torch.tensor([1e-7, -2e-7, 3e-8])
    back = geometry.so3_log(geometry.so3_exp(rotvec))
    assert torch.allclose(back, rotvec, atol=1e-6)


def test_log_near_pi():
    axis = torch.tensor([[0.3, -0.5, 0.8]], dtype=torch.float64)
    axis = axis / axis.norm()
    rotvec = axis * (math.pi - 1e-5)
    back = geometry.so3_log(geometry.so3_exp(rotvec))
    assert torch.allclose(back, rotvec, atol=1e-6)


def test_exp_is_a_rotation():
    rot = geometry.so3_exp(torch.randn(50, 3, dtype=torch.float64))
    eye = torch.eye(3, dtype=torch.float64).expand(50, 3, 3)
    assert torch.allclose(rot @ rot.transpose(-1, -2), eye, atol=1e-12)
    assert torch.allclose(torch.linalg.det(rot), torch.ones(50, dtype=torch.float64))


def test_pose_vec_round_trip_and_inverse():
    vec = torch.cat([torch.randn(100, 3), torch.randn(100, 3) * 0.5], dim=-1).double()
    mat = geometry.pose_vec_to_mat(vec)
    assert torch.allclose(geometry.mat_to_pose_vec(mat), vec, atol=1e-6)
    eye = torch.eye(4, dtype=torch.float64).expand(100, 4, 4)
    assert torch.allclose(geometry.compose(mat, geometry.invert_pose(mat)), eye, atol=1e-6)
    assert torch.allclose(geometry.invert_pose(mat), torch.linalg.inv(mat), atol=1e-6)


def test_one_increment_in_python_floats_equals_the_batched_exponential():
    vecs = torch.cat([torch.randn(50, 3), torch.randn(50, 3) * 0.5], dim=-1).double()
    vecs[0, 3:] = 0.0
    vecs[1, 3:] = torch.tensor([3e-5, -2e-5, 1e-5])  # below the small-angle threshold
    vecs[2, 3:] = torch.tensor([2.0, -1.5, 0.5])
    for vec in vecs:
        one = geometry.increment_to_mat(vec)
        assert one.dtype == torch.float64
        assert torch.allclose(one, geometry.pose_vec_to_mat(vec), atol=1e-12)


def test_a_float32_motion_rebuilt_in_python_floats_equals_the_batched_round_trip():
    vecs = torch.cat([torch.randn(50, 3), torch.randn(50, 3) * 0.5], dim=-1).double()
    vecs[0, 3:] = 0.0
    vecs[1, 3:] = torch.tensor([3e-5, -2e-5, 1e-5])  # below the small-angle threshold
    vecs[2, 3:] = torch.tensor([3.1405, 0.0, 0.0])  # near pi: the axis from R + I
    vecs[3, 3:] = torch.tensor([0.0, -3.1414, 0.001])
    for vec in vecs:
        motion = geometry.pose_vec_to_mat(vec).float()
        batched = geometry.pose_vec_to_mat(geometry.mat_to_pose_vec(motion.double()))
        rebuilt = geometry.rigid_float64(motion)
        assert rebuilt.dtype == np.float64
        np.testing.assert_allclose(rebuilt, batched.numpy(), atol=1e-12)
        rotation = rebuilt[:3, :3]
        np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-14)


def test_compose_is_associative_chain():
    a, b, c = (geometry.pose_vec_to_mat(torch.randn(6, dtype=torch.float64)) for _ in range(3))
    left = geometry.compose(geometry.compose(a, b), c)
    right = geometry.compose(a, geometry.compose(b, c))
    assert torch.allclose(left, right, atol=1e-12)


def test_exp_gradient_finite_at_zero():
    rotvec = torch.zeros(1, 3, dtype=torch.float64, requires_grad=True)
    geometry.pose_vec_to_mat(
        torch.cat([torch.zeros(1, 3, dtype=torch.float64), rotvec], -1)
    ).sum().backward()
    assert torch.isfinite(rotvec.grad).all()


def test_scale_intrinsics():
    k = _intrinsics()
    scaled = geometry.scale_intrinsics(k, 0.5, 0.25)
    assert scaled[0, 0, 0] == 60.0 and scaled[0, 0, 2] == (63.5 + 0.5) / 2 - 0.5
    assert scaled[0, 1, 1] == 27.5 and scaled[0, 1, 2] == (31.5 + 0.5) / 4 - 0.5
    assert scaled[0, 2, 2] == 1.0


def test_scaled_intrinsics_project_where_area_pooling_moves_a_point():
    """A pyramid level (2x2 area pooling) shows a point where its scaled K projects it."""
    k = torch.tensor([[100.0, 0.0, 40.3], [0.0, 100.0, 23.7], [0.0, 0.0, 1.0]])
    k = k.double()
    point = torch.tensor([0.21, -0.07, 5.0], dtype=torch.float64)
    v, u = torch.meshgrid(torch.arange(48.0), torch.arange(80.0), indexing="ij")
    u0, v0, w0 = k @ point
    spot = torch.exp(-((u - u0 / w0) ** 2 + (v - v0 / w0) ** 2) / (2 * 3.0**2))
    pooled = F.avg_pool2d(F.avg_pool2d(spot[None, None].double(), 2), 2)[0, 0]
    v4, u4 = torch.meshgrid(torch.arange(12.0), torch.arange(20.0), indexing="ij")
    found = ((u4 * pooled).sum() / pooled.sum(), (v4 * pooled).sum() / pooled.sum())
    u1, v1, w1 = geometry.scale_intrinsics(k, 0.25, 0.25) @ point
    assert abs(found[0] - u1 / w1) < 0.01 and abs(found[1] - v1 / w1) < 0.01


def test_backproject_then_project_is_identity():
    k = _intrinsics(2)
    depth = torch.rand(2, 1, 8, 10, dtype=torch.float64) * 20 + 1
    pixels, in_front = geometry.project(geometry.backproject(depth, k), k)
    grid = geometry.pixel_grid(8, 10, depth)[:2]
    assert in_front.all()
    assert torch.allclose(pixels, grid.expand(2, 2, 80), atol=1e-9)


def test_identity_warp_returns_the_image():
    img = _texture(64, 128)
    depth = torch.full((1, 1, 64, 128), 7.0, dtype=torch.float64)
    warped, valid = geometry.inverse_warp(
        img, depth, torch.eye(4, dtype=torch.float64)[None], _intrinsics()
    )
    assert torch.allclose(warped, img, atol=1e-12)
    assert valid.all()


def test_fronto_parallel_plane_translation_shifts_by_parallax():
    img = _texture(64, 128)
    k = _intrinsics()
    z, tx = 10.0, 0.5
    depth = torch.full((1, 1, 64, 128), z, dtype=torch.float64)
    t_source_target = torch.eye(4, dtype=torch.float64)[None].clone()
    t_source_target[0, 0, 3] = tx
    warped, valid = geometry.inverse_warp(img, depth, t_source_target, k)
    shift = k[0, 0, 0].item() * tx / z  # 6 px: target pixel u samples source u + shift
    assert shift == pytest.approx(6.0)
    assert torch.allclose(warped[..., :-6], img[..., 6:], atol=1e-9)
    assert valid[..., :-6].all() and not valid[..., -5:].any()


def test_pure_rotation_equals_homography():
    img = _texture(64, 128)
    k = _intrinsics()
    rot = geometry.so3_exp(torch.tensor([[0.01, -0.03, 0.02]], dtype=torch.float64))
    t = torch.eye(4, dtype=torch.float64)[None].clone()
    t[0, :3, :3] = rot
    depth = torch.rand(1, 1, 64, 128, dtype=torch.float64) * 50 + 2  # depth must not matter
    warped, valid = geometry.inverse_warp(img, depth, t, k)
    homography = k[0] @ rot[0] @ torch.linalg.inv(k[0])
    p = homography @ geometry.pixel_grid(64, 128, img)
    u, v = (p[:2] / p[2:]).reshape(2, 64, 128)
    grid = torch.stack([2 * u / 127 - 1, 2 * v / 63 - 1], dim=-1)[None]
    expected = torch.nn.functional.grid_sample(
        img, grid, align_corners=True, padding_mode="border"
    )
    assert torch.allclose(warped, expected, atol=1e-9)
    assert valid.mean() > 0.8


def test_disparity_depth_round_trip():
    depth = torch.rand(3, 1, 4, 5) * 79 + 1
    disp = geometry.depth_to_disparity(depth, 720.0, 0.54)
    assert torch.allclose(geometry.disparity_to_depth(disp, 720.0, 0.54), depth, rtol=1e-5)
    assert geometry.disparity_to_depth(torch.zeros(1), 720.0, 0.54).isfinite().all()
