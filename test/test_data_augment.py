"""The paper's augmentations keep a window's geometry true: checked against the renderer."""

import cv2
import numpy as np
import pytest
from photometric_testkit import stereo_error, temporal_error

from sganvo_ros.data.augment import AugmentConfig, Window, augment_window, edge_free_zoom
from sganvo_ros.data.camera_rig import kitti_rig
from sganvo_ros.data.synth import right_camera_pose
from sganvo_ros.data.synth_drive import random_drive
from sganvo_ros.data.synth_world import SynthWorld

MAX_PHOTOMETRIC_ERROR = 0.02
ONLY_SWAP = AugmentConfig(
    enabled=True, jitter_probability=0, rotation_probability=0, swap_probability=1
)
ONLY_ROTATION = AugmentConfig(
    enabled=True,
    jitter_probability=0,
    rotation_probability=1,
    max_rotation_deg=1.0,
    swap_probability=0,
)
ONLY_JITTER = AugmentConfig(
    enabled=True, jitter_probability=1, rotation_probability=0, swap_probability=0
)
ONLY_REVERSAL = AugmentConfig(
    enabled=True,
    jitter_probability=0,
    rotation_probability=0,
    swap_probability=0,
    reverse_probability=1,
)


@pytest.fixture(scope="module")
def scene():
    rig = kitti_rig(416, 128)
    drive = random_drive(6, seed=2)
    world = SynthWorld.build(drive.path, seed=2)
    poses = drive.poses[3:5]
    views = {"left": [], "right": [], "left_depth": [], "right_depth": []}
    for pose in poses:
        for side, camera in (("left", pose), ("right", right_camera_pose(pose, rig.baseline))):
            image, depth = world.render(camera, rig.intrinsics, rig.width, rig.height)
            views[side].append(np.clip(image, 0, 1))
            views[side + "_depth"].append(depth)
    window = Window(
        np.stack(views["left"]),
        np.stack(views["right"]),
        rig.intrinsics.copy(),
        rig.baseline,
        poses.copy(),
    )
    return rig, world, window, np.stack(views["left_depth"]), np.stack(views["right_depth"])


def test_disabled_augmentation_changes_nothing(scene):
    _, _, window, _, _ = scene
    out = augment_window(window, AugmentConfig(enabled=False), np.random.default_rng(0))
    assert out is window


def test_swap_with_flip_is_the_mirrored_rig(scene):
    rig, _, window, _, right_depth = scene
    out = augment_window(window, ONLY_SWAP, np.random.default_rng(0))
    np.testing.assert_array_equal(out.left, window.right[:, :, ::-1])
    np.testing.assert_array_equal(out.right, window.left[:, :, ::-1])
    assert out.intrinsics[0, 2] == rig.width - 1 - rig.intrinsics[0, 2]
    assert out.baseline == window.baseline
    new_left_depth = right_depth[:, :, ::-1]
    for t in range(2):
        error = stereo_error(
            out.left[t], out.right[t], new_left_depth[t], out.intrinsics, out.baseline
        )
        assert error < MAX_PHOTOMETRIC_ERROR
    prev_from_cur = np.linalg.inv(out.gt_pose[0]) @ out.gt_pose[1]
    error = temporal_error(
        out.left[0],
        out.left[1],
        new_left_depth[0],
        new_left_depth[1],
        prev_from_cur,
        out.intrinsics,
    )
    assert error < MAX_PHOTOMETRIC_ERROR


def test_rotation_is_the_turned_camera(scene):
    """Every pixel of a turned view is the scene seen by the turned, slightly zoomed camera."""
    rig, world, window, _, _ = scene
    out = augment_window(window, ONLY_ROTATION, np.random.default_rng(1))
    assert not np.allclose(out.gt_pose, window.gt_pose)
    zoom = out.intrinsics[0, 0] / rig.intrinsics[0, 0]
    assert 1.0 < zoom < 1.15 and out.intrinsics[1, 1] / rig.intrinsics[1, 1] == zoom
    np.testing.assert_array_equal(out.intrinsics[:2, 2], rig.intrinsics[:2, 2])
    for t in range(2):
        turn = np.linalg.inv(window.gt_pose[t]) @ out.gt_pose[t]
        angle = np.degrees(np.arccos((np.trace(turn[:3, :3]) - 1) / 2))
        assert 0 < angle < np.sqrt(3) + 1e-9 and np.allclose(turn[:3, 3], 0, atol=1e-12)
        expected, _ = world.render(out.gt_pose[t], out.intrinsics, rig.width, rig.height)
        error = np.abs(out.left[t] - np.clip(expected, 0, 1))
        assert error.mean() < 0.02
        # No repeated-edge band: the outermost 8 pixels match the scene like the rest.
        edges = np.concatenate([error[:8].ravel(), error[-8:].ravel()])
        edges = np.concatenate([edges, error[:, :8].ravel(), error[:, -8:].ravel()])
        assert edges.mean() < 0.02
        right_pose = right_camera_pose(window.gt_pose[t], rig.baseline) @ turn
        expected, _ = world.render(right_pose, out.intrinsics, rig.width, rig.height)
        assert np.abs(out.right[t] - np.clip(expected, 0, 1)).mean() < 0.02


def test_edge_free_zoom_is_the_smallest_that_keeps_the_source():
    rig = kitti_rig(416, 128)
    yaw = cv2.Rodrigues(np.array([0.0, np.radians(1.0), 0.0]))[0]
    zoom = edge_free_zoom(rig.intrinsics, yaw[None], rig.width, rig.height)
    assert edge_free_zoom(rig.intrinsics, np.eye(3)[None], rig.width, rig.height) == 1.0
    # A 1 degree turn moves the image about fx * tan(1 deg) pixels sideways.
    shift = rig.intrinsics[0, 0] * np.tan(np.radians(1.0))
    assert zoom == pytest.approx(1 + 2 * shift / (rig.width - 1), rel=0.05)


def test_colour_jitter_is_one_transform_for_the_whole_window(scene):
    _, _, window, _, _ = scene
    same = Window(
        window.left, window.left.copy(), window.intrinsics, window.baseline, window.gt_pose
    )
    out = augment_window(same, ONLY_JITTER, np.random.default_rng(2))
    np.testing.assert_array_equal(out.left, out.right)
    assert out.left.dtype == np.float32 and 0 <= out.left.min() and out.left.max() <= 1
    assert not np.allclose(out.left, window.left, atol=1e-3)
    again = augment_window(same, ONLY_JITTER, np.random.default_rng(2))
    np.testing.assert_array_equal(out.left, again.left)
    np.testing.assert_array_equal(out.gt_pose, window.gt_pose)


def test_time_reversal_is_the_same_drive_backwards(scene):
    """Each motion of the reversed window is the inverse of the original's, and true."""
    rig, _, window, left_depth, _ = scene
    out = augment_window(window, ONLY_REVERSAL, np.random.default_rng(3))
    np.testing.assert_array_equal(out.left, window.left[::-1])
    np.testing.assert_array_equal(out.right, window.right[::-1])
    np.testing.assert_array_equal(out.intrinsics, window.intrinsics)
    forward = np.linalg.inv(window.gt_pose[0]) @ window.gt_pose[1]
    backward = np.linalg.inv(out.gt_pose[0]) @ out.gt_pose[1]
    np.testing.assert_allclose(backward, np.linalg.inv(forward), atol=1e-12)
    assert np.linalg.norm(forward[:3, 3]) > 0.1  # the drive moves: the check has teeth
    depth = left_depth[::-1]
    error = temporal_error(
        out.left[0], out.left[1], depth[0], depth[1], backward, out.intrinsics
    )
    assert error < MAX_PHOTOMETRIC_ERROR
    wrong_way = temporal_error(
        out.left[0], out.left[1], depth[0], depth[1], forward, out.intrinsics
    )
    assert wrong_way > 2 * error



def test_reversal_probability_is_checked():
    with pytest.raises(ValueError, match="reverse_probability"):
        AugmentConfig(reverse_probability=1.5)
