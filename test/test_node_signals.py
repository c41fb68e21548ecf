"""SIGINT and SIGTERM stop a real ``vo_node`` process cleanly: exit 0, trajectory written.

docker and systemd stop a container or service with SIGTERM, so it must end the node as
Ctrl-C does, after the trajectory file is written.
"""

import signal
import subprocess
import sys
from pathlib import Path

import pytest
import rclpy
from vo_testkit import (
    PERIOD_NS,
    START_NS,
    Recorder,
    Spinner,
    StereoDriver,
    bag_topic_arguments,
    isolate_ros,
    texture_frames,
    wait_until,
)

from sganvo_ros.pose_file import read_poses

pytestmark = pytest.mark.ros
isolate_ros()
ROOT = Path(__file__).resolve().parents[1]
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
    with log_path.open("w") as log:
        node = subprocess.Popen(
            [sys.executable, "-m", "sganvo_ros.ros.node", "--ros-args"]
            + ["-p", f"checkpoint:={checkpoint}", "-p", f"trajectory_file:={trajectory}"]
            + ["-p", "qos_reliability:=reliable", "-p", "publish_depth:=false"]
            + bag_topic_arguments(),
            cwd=ROOT,
            stdout=log,
            stderr=log,
        )
        try:
            feed(FRAMES)
            node.send_signal(signum)
            node.wait(timeout=WAIT)
        finally:
            if node.poll() is None:
                node.kill()
                node.wait()
    text = log_path.read_text()
    assert node.returncode == 0, text
    assert f"{signum.name} received: shutting down" in text
    frames, _ = read_poses(trajectory)
    assert list(frames) == [0, 1, 2]
