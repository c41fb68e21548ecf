"""SIGINT and SIGTERM stop a real ``vo_node`` process cleanly: exit 0, trajectory written.

docker and systemd stop a container or service with SIGTERM, so it must end the node as
Ctrl-C does, after the trajectory file is written.
"""

import signal

import pytest
import rclpy
from vo_testkit import (
    PERIOD_NS,
    START_NS,
    Recorder,
    Spinner,
    StereoDriver,
    isolate_ros,
    texture_frames,
    wait_until,
)

from sganvo_ros.pose_file import read_poses
from sganvo_ros.ros.demo import start_vo_node, stop_vo_node
from sganvo_ros.ros.node_settings import bag_topic_parameters

pytestmark = pytest.mark.ros
isolate_ros()
FRAMES = texture_frames(3)
WAIT = 30.0


def feed(frames) -> None:
    """Send ``frames`` to the running vo_node, each after the previous one's odometry."""
    spinner = Spinner()
    try:
        harness = spinner.add(rclpy.create_node("harness", context=spinner.context))
        driver = StereoDriver(harness)
        recorder = Recorder(harness)
        driver.wait_for_subscribers(timeout=60)
        for i, (left, right) in enumerate(frames):
            before = recorder.count("odom")
            driver.send(left, right, START_NS + i * PERIOD_NS)
            wait_until(lambda b=before: recorder.count("odom") > b, WAIT, f"odometry {i}")
    finally:
        spinner.close()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_shutdown_signal_writes_the_trajectory_and_exits_0(checkpoint, tmp_path, signum):
    trajectory = tmp_path / "trajectory.txt"
    log_path = tmp_path / "vo_node.log"
    parameters = {
        "checkpoint": checkpoint,
        "trajectory_file": trajectory,
        "qos_reliability": "reliable",
        "publish_depth": "false",
        **bag_topic_parameters(),
    }
    node = start_vo_node(parameters, log_path)
    try:
        feed(FRAMES)
    finally:
        returncode = stop_vo_node(node, timeout_s=WAIT, signum=signum)
    text = log_path.read_text()
    assert returncode == 0, text
    assert f"{signum.name} received: shutting down" in text
    frames, _ = read_poses(trajectory)
    assert list(frames) == [0, 1, 2]
