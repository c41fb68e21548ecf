"""KITTI raw ``_sync`` drives: real stamps, OXTS ground truth, both pairs, -> bag -> frames."""

import calendar
import logging

import numpy as np
import pytest
from kitti_testkit import (
    BASELINE_M,
    DRIVE,
    EAST_M,
    FIRST_STAMP,
    IMU_TO_VELO,
    LEFT_OFFSET_M,
    PERIOD_NS,
    R_RECT,
    VELO_TO_CAM,
    YAW,
    oxts_line,
    raw_drive,
    raw_projection,
)
from rosbags.rosbag2 import Reader

from sganvo_ros.data import open_stereo_source
from sganvo_ros.data.camera_pair import COLOR, GRAY
from sganvo_ros.data.kitti import read_rgb
from sganvo_ros.data.kitti2bag import main as kitti2bag
from sganvo_ros.data.kitti_raw import KittiRawDrive, is_raw_drive, parse_timestamp
from sganvo_ros.data.oxts import imu_poses, read_oxts_packet

FRAMES = 4


def _first_stamp_ns() -> int:
    seconds = calendar.timegm((2011, 9, 26, 13, 2, 25, 0, 0, 0))
    return seconds * 1_000_000_000 + 964_389_445


def _camera_from_imu() -> np.ndarray:
    """``T_cam2_imu`` of the fixture, built here from the rig's pieces."""
    offset = np.eye(4)
    offset[0, 3] = LEFT_OFFSET_M
    rect = np.eye(4)
    rect[:3, :3] = R_RECT
    return offset @ rect @ VELO_TO_CAM @ IMU_TO_VELO


def _yaw(angle: float) -> np.ndarray:
    rotation = np.eye(4)
    rotation[:2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
    return rotation


def test_timestamps_keep_nanoseconds_as_utc():
    assert parse_timestamp(FIRST_STAMP) == _first_stamp_ns()
    assert parse_timestamp("2011-09-26 13:02:25") == _first_stamp_ns() - 964_389_445
    with pytest.raises(ValueError, match="not a"):
        parse_timestamp("26.09.2011 13:02:25")


def test_oxts_poses_are_the_mercator_projection_scaled_at_the_first_latitude(tmp_path):
    packets = []
    for number, (east, yaw) in enumerate(zip(EAST_M, YAW, strict=True)):
        (tmp_path / f"{number}.txt").write_text(oxts_line(east, yaw))
        packets.append(read_oxts_packet(tmp_path / f"{number}.txt"))
    poses = imu_poses(np.stack(packets))
    np.testing.assert_allclose(poses[:, 0, 3], EAST_M, atol=1e-6)
    np.testing.assert_allclose(poses[:, 1:3, 3], 0, atol=1e-6)
    np.testing.assert_allclose(poses[3, :3, :3], _yaw(0.1)[:3, :3], atol=1e-12)


def test_raw_drive_becomes_a_bag_at_its_real_stamps_with_camera_ground_truth(tmp_path, caplog):
    drive = raw_drive(tmp_path, FRAMES)
    assert is_raw_drive(drive) and drive.name == DRIVE
    bag = tmp_path / "bag"
    with caplog.at_level(logging.INFO):
        assert kitti2bag([str(drive), "--out", str(bag)]) == 0
    assert "color cameras 2, 3" in caplog.text
    with Reader(bag) as reader:
        topics = {connection.topic for connection in reader.connections}
    assert topics == {*vars(COLOR.topics).values()}
    frames = list(open_stereo_source(bag))
    assert [f.stamp_ns for f in frames] == [_first_stamp_ns() + i * PERIOD_NS for i in range(4)]
    camera_from_imu = _camera_from_imu()
    for i, frame in enumerate(frames):
        name = f"{i:010d}.png"
        np.testing.assert_array_equal(frame.left, read_rgb(drive / "image_02/data" / name))
        np.testing.assert_array_equal(frame.right, read_rgb(drive / "image_03/data" / name))
        np.testing.assert_array_equal(frame.intrinsics, raw_projection(2, 32, 16)[:, :3])
        assert frame.baseline == pytest.approx(BASELINE_M)
        # The car drives EAST_M[i] along the IMU's x and turns by YAW[i]; seen from the camera.
        motion = _yaw(YAW[i])
        motion[0, 3] = EAST_M[i]
        expected = camera_from_imu @ motion @ np.linalg.inv(camera_from_imu)
        np.testing.assert_allclose(frame.gt_pose, expected, atol=1e-6)
    # Forward is the camera's z (tilted by R_rect's 0.01 rad): the conversion is not the IMU's.
    assert frames[1].gt_pose[2, 3] == pytest.approx(np.cos(0.01), abs=1e-6)


def test_gray_pair_of_a_raw_drive_is_mono8_with_its_own_calibration(tmp_path):
    drive = raw_drive(tmp_path, 3, cameras=(0, 1), oxts=False)
    bag = tmp_path / "bag"
    assert kitti2bag([str(drive), "--out", str(bag)]) == 0
    with Reader(bag) as reader:
        topics = {connection.topic for connection in reader.connections}
    assert topics == {*vars(GRAY.topics).values()} - {GRAY.topics.ground_truth}
    frames = list(open_stereo_source(bag))
    assert len(frames) == 3 and all(frame.gt_pose is None for frame in frames)
    assert frames[0].baseline == pytest.approx(BASELINE_M)
    np.testing.assert_array_equal(frames[0].left, read_rgb(drive / "image_00/data/0000000000.png"))


def test_cameras_gray_picks_the_gray_pair_where_both_exist(tmp_path):
    drive = raw_drive(tmp_path, 3)
    gray = KittiRawDrive(drive, cameras="gray")
    assert gray.cameras is GRAY
    np.testing.assert_array_equal(gray.frame(0).left[..., 0], gray.frame(0).left[..., 1])
    assert KittiRawDrive(drive).cameras is COLOR


def test_without_extrinsics_the_drive_has_no_ground_truth_and_says_why(tmp_path, caplog):
    drive = raw_drive(tmp_path, 3, extrinsics=False)
    with caplog.at_level(logging.WARNING):
        raw = KittiRawDrive(drive)
    assert raw.poses is None
    assert "calib_velo_to_cam.txt" in caplog.text


def test_a_raw_drive_opens_as_a_stereo_source(tmp_path):
    drive = raw_drive(tmp_path, 3)
    frames = list(open_stereo_source(drive))
    assert [frame.index for frame in frames] == [0, 1, 2]
    assert frames[0].stamp_ns == _first_stamp_ns()
