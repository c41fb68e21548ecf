"""A synthetic bag through sganvo-play (one process) into vo_node (another), recorded here.

The recorded odometry must equal what the offline odometer computes from the same bag,
frame for frame, with none dropped at the bag's real rate. The node takes reliable input
here (as from ``ros2 bag play``), so a frame lost in DDS discovery cannot mask a drop in
the node; the best-effort default is exercised by test_ros2_run and test_node.
"""

import os
import signal
import subprocess
import sys

import numpy as np
import pytest
import rclpy
from vo_testkit import (
    Recorder,
    Spinner,
    bag_topic_arguments,
    isolate_ros,
    make_checkpoint,
    synthetic_bag,
    wait_until,
)

from sganvo_ros.data.stereo_source import open_stereo_source
from sganvo_ros.data.topics import StereoTopics
from sganvo_ros.pose_file import read_poses
from sganvo_ros.ros.conversion import camera_to_base, extrinsic_matrix, pose_to_matrix, stamp_to_ns
from sganvo_ros.vo.covariance import conjugate_covariance
from sganvo_ros.vo.odometer import Odometer

pytestmark = pytest.mark.ros
isolate_ros()
FRAMES = 30


def _offline(checkpoint, bag):
    odometer = Odometer.from_checkpoint(checkpoint)
    stamps, estimates = [], []
    for frame in open_stereo_source(bag):
        estimate = odometer.step(
            frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
        )
        stamps.append(frame.stamp_ns)
        estimates.append(estimate)
    return stamps, estimates


def test_played_bag_gives_the_offline_trajectory_without_drops(tmp_path):
    checkpoint = make_checkpoint(tmp_path / "tiny.pt")
    bag = synthetic_bag(tmp_path / "drive", FRAMES)
    trajectory = tmp_path / "trajectory.txt"
    env = os.environ.copy()
    node_log = (tmp_path / "vo_node.log").open("w")
    node = subprocess.Popen(
        [sys.executable, "-m", "sganvo_ros.ros.node", "--ros-args"]
        + ["-p", f"checkpoint:={checkpoint}", "-p", f"trajectory_file:={trajectory}"]
        + ["-p", "status_period:=0.2", "-p", "qos_reliability:=reliable"]
        + bag_topic_arguments(),
        env=env,
        stderr=node_log,
        stdout=node_log,
    )
    spinner = Spinner()
    try:
        recorder = Recorder(spinner.add(rclpy.create_node("recorder", context=spinner.context)))
        wait_until(lambda: recorder.count("status") > 0, 60, "vo_node to start")
        topics = StereoTopics()
        play = subprocess.run(
            [sys.executable, "-m", "sganvo_ros.ros.play", str(bag), "--wait-for-subscribers", "30"]
            + ["--topics", topics.left_image, topics.right_image]
            + [topics.left_info, topics.right_info],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert play.returncode == 0, play.stderr
        wait_until(lambda: recorder.count("odom") >= FRAMES, 60, f"{FRAMES} odometry messages")
        wait_until(
            lambda: recorder.latest_status().get("processed") == str(FRAMES), 30, "final status"
        )
        status = recorder.latest_status()
    finally:
        node.send_signal(signal.SIGINT)
        node.wait(timeout=30)
        spinner.close()
        node_log.close()
    log = (tmp_path / "vo_node.log").read_text()
    assert node.returncode == 0, log
    assert status["dropped"] == "0" and status["pairs"] == str(FRAMES), status

    stamps, estimates = _offline(checkpoint, bag)
    offline = np.stack([e.t_odom_cam for e in estimates])
    odometry = recorder.get("odom")
    assert [stamp_to_ns(m.header.stamp) for m in odometry] == stamps
    t_base_cam = extrinsic_matrix([0.0, 0.0, 0.0], [-0.5, 0.5, -0.5, 0.5])
    expected = np.stack([camera_to_base(p, t_base_cam) for p in offline])
    recorded = np.stack([pose_to_matrix(m.pose.pose) for m in odometry])
    np.testing.assert_allclose(recorded, expected, atol=1e-5)
    assert np.abs(offline[-1][:3, 3]).max() > 1e-4  # the trajectory is not trivially still

    # The covariances are the offline ones (covariance.txt's step covariance), on the base.
    assert sum(e.covariance_source == "alignment" for e in estimates) >= FRAMES // 2
    for message, estimate in zip(odometry, estimates, strict=True):
        dt2 = (estimate.dt_s or 1.0) ** 2
        twist = conjugate_covariance(estimate.step_covariance, estimate.t_prev_cur, t_base_cam)
        pose = conjugate_covariance(estimate.pose_covariance, estimate.t_odom_cam, t_base_cam)
        np.testing.assert_allclose(
            np.reshape(message.twist.covariance, (6, 6)),
            twist / dt2,
            rtol=1e-6,
            atol=1e-6 * np.abs(twist / dt2).max(),
        )
        np.testing.assert_allclose(
            np.reshape(message.pose.covariance, (6, 6)),
            pose,
            rtol=1e-6,
            atol=1e-6 * np.abs(pose).max(),
        )

    frames, written = read_poses(trajectory)  # written on shutdown, for sganvo-eval
    assert list(frames) == list(range(FRAMES))
    np.testing.assert_allclose(written, offline, atol=1e-5)
