"""vo_node's /diagnostics and lost tracking, fed and recorded over DDS (a domain of its own)."""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from vo_testkit import (
    BASELINE,
    INTRINSICS,
    PERIOD_NS,
    START_NS,
    isolate_ros,
    send_and_wait,
    stereo_messages,
    texture_frames,
    tiny_model,
    wait_until,
)

from sganvo_ros.pose_file import read_poses
from sganvo_ros.ros.conversion import camera_to_base, extrinsic_matrix, pose_to_matrix, stamp_to_ns
from sganvo_ros.vo.odometer import LOST_VARIANCE, Odometer

pytestmark = pytest.mark.ros
isolate_ros()
FRAMES = texture_frames(6)
WAIT = 30.0


def brighter(image: np.ndarray) -> np.ndarray:
    return np.clip(image.astype(np.int16) + 120, 0, 255).astype(np.uint8)


def offline_base_poses(indices):
    odometer = Odometer(tiny_model())
    t_base_cam = extrinsic_matrix([0.0, 0.0, 0.0], [-0.5, 0.5, -0.5, 0.5])
    poses = []
    for i in indices:
        left, right = FRAMES[i]
        estimate = odometer.step(left, right, INTRINSICS, START_NS + i * PERIOD_NS, BASELINE)
        poses.append(camera_to_base(estimate.t_odom_cam, t_base_cam))
    return np.stack(poses)


def test_diagnostics_name_the_node_and_camera_and_warn_while_camera_info_is_missing(node_rig):
    node, driver, recorder = node_rig.start()
    wait_until(lambda: recorder.latest_health() is not None, WAIT, "a /diagnostics message")
    health = recorder.latest_health()
    assert health.name == "vo_node: visual odometry"
    assert health.hardware_id == "/kitti/camera_color_left/image_rect"  # no image yet
    left, right, left_info, right_info = stereo_messages(*FRAMES[0], START_NS)
    driver.left.publish(left)
    driver.right.publish(right)

    def says(words):
        return lambda: words in (recorder.latest_health() or DiagnosticStatus()).message

    wait_until(says("waiting for CameraInfo on /kitti/camera_color_left/camera_info"), WAIT, "")
    health = recorder.latest_health()
    assert health.level == DiagnosticStatus.WARN and health.hardware_id == "camera_color_left"
    driver.left_info.publish(left_info)
    driver.right_info.publish(right_info)
    wait_until(lambda: recorder.count("odom") == 1, WAIT, "the parked pair's odometry")
    wait_until(says("tracking: 1 frames processed"), WAIT, "an OK status")
    assert recorder.latest_health().level == DiagnosticStatus.OK


def test_a_lost_frame_publishes_the_held_pose_as_unknown_and_tracking_comes_back(
    node_rig, tmp_path
):
    """Frame 3 jumps in brightness: lost, counted, its odometry the held pose at 1e9."""
    node, driver, recorder = node_rig.start(trajectory_file=str(tmp_path / "trajectory.txt"))
    send_and_wait(driver, recorder, FRAMES[:3])
    before = recorder.count("odom")
    driver.send(*[brighter(image) for image in FRAMES[3]], START_NS + 3 * PERIOD_NS)
    wait_until(lambda: recorder.count("odom") > before, WAIT, "odometry of the lost frame")
    wait_until(
        lambda: recorder.latest_status().get("lost_frames") == "1", WAIT, "the lost frame"
    )
    health = recorder.latest_health()
    assert health.level == DiagnosticStatus.WARN
    assert health.message.startswith("tracking lost: photometric residual")
    send_and_wait(driver, recorder, FRAMES[4:5], first_index=4)

    odometry = recorder.get("odom")
    assert [stamp_to_ns(m.header.stamp) for m in odometry] == [
        START_NS + i * PERIOD_NS for i in range(5)
    ]
    lost = odometry[3]
    np.testing.assert_array_equal(
        pose_to_matrix(lost.pose.pose), pose_to_matrix(odometry[2].pose.pose)
    )
    unknown = LOST_VARIANCE * np.eye(6).ravel()
    np.testing.assert_array_equal(np.asarray(lost.pose.covariance), unknown)
    np.testing.assert_array_equal(np.asarray(lost.twist.covariance), unknown)
    assert lost.twist.twist.linear.x == lost.twist.twist.angular.z == 0.0
    # the frames around it go on as if the lost frame never came
    tracked = [pose_to_matrix(odometry[i].pose.pose) for i in (0, 1, 2, 4)]
    np.testing.assert_allclose(tracked, offline_base_poses([0, 1, 2, 4]), atol=1e-9)
    assert max(np.asarray(odometry[4].pose.covariance)) < 1e-6 * LOST_VARIANCE  # known again
    assert len(recorder.get("path")[-1].poses) == 4
    wait_until(lambda: recorder.count("depth") == 4, WAIT, "depth of the tracked frames")
    status = node.status()
    assert status["processed"] == 5 and status["lost_frames"] == 1
    wait_until(lambda: recorder.latest_health().level == DiagnosticStatus.OK, WAIT, "tracking")
    node.close()
    frames, _ = read_poses(tmp_path / "trajectory.txt")
    assert list(frames) == [0, 1, 2, 4]
