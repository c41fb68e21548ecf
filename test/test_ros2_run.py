"""``ros2 run sganvo_ros vo_node --ros-args --params-file ...``, for real.

colcon builds the package into a temporary prefix; the program is found through the ament
index exactly as ``ros2 run`` does (``<prefix>/lib/sganvo_ros/vo_node``) and started with
the installed config, and it must answer with odometry.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from vo_testkit import (
    PERIOD_NS,
    START_NS,
    Recorder,
    Spinner,
    StereoDriver,
    isolate_ros,
    make_checkpoint,
    texture_frames,
    wait_until,
)

pytestmark = pytest.mark.ros
isolate_ros()
ROOT = Path(__file__).resolve().parents[1]


def _colcon_build(workspace: Path) -> Path:
    result = subprocess.run(
        [sys.executable, "-m", "colcon", "--log-base", str(workspace / "log"), "build"]
        + ["--base-paths", str(ROOT), "--build-base", str(workspace / "build")]
        + ["--install-base", str(workspace / "install")],
        cwd=workspace,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return workspace / "install"


def test_installed_vo_node_runs_with_the_installed_config(tmp_path, monkeypatch):
    install = _colcon_build(tmp_path)
    prefix = install / "sganvo_ros"
    site = next((prefix / "lib").glob("python3*/site-packages"))
    # what sourcing install/setup.sh would set
    monkeypatch.setenv(
        "AMENT_PREFIX_PATH",
        os.pathsep.join([str(prefix), os.environ.get("AMENT_PREFIX_PATH", "")]),
    )
    monkeypatch.setenv(
        "PYTHONPATH", os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])
    )
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    executable = Path(get_package_prefix("sganvo_ros")) / "lib" / "sganvo_ros" / "vo_node"
    assert executable.is_file() and os.access(executable, os.X_OK)
    config = Path(get_package_share_directory("sganvo_ros")) / "config" / "vo_node.yaml"
    assert config.is_file()
    assert (config.parent / "fastdds_large_images.xml").is_file()  # for big images (README)

    checkpoint = make_checkpoint(tmp_path / "tiny.pt")
    log_path = tmp_path / "vo_node.log"
    with log_path.open("w") as log:
        node = subprocess.Popen(
            [str(executable), "--ros-args", "--params-file", str(config)]
            + ["-p", f"checkpoint:={checkpoint}"],
            env=os.environ.copy(),
            stdout=log,
            stderr=log,
        )
        spinner = Spinner()
        try:
            harness = spinner.add(rclpy.create_node("harness", context=spinner.context))
            driver = StereoDriver(harness)
            recorder = Recorder(harness)
            driver.wait_for_subscribers(timeout=60)
            frames = texture_frames(3)
            # DDS matches each end on its own: until vo_node's best-effort subscriptions have
            # matched back, what is sent is lost, so the first frame goes out until it counts
            sends = 0
            while recorder.count("odom") == 0:
                assert sends < 300, "vo_node never answered"
                driver.send(*frames[0], START_NS)
                sends += 1
                time.sleep(0.1)
            for i, (left, right) in enumerate(frames[1:], start=1):
                before = recorder.count("odom")
                driver.send(left, right, START_NS + i * PERIOD_NS)
                wait_until(lambda b=before: recorder.count("odom") > b, 30, f"odometry {i}")
        finally:
            node.send_signal(signal.SIGINT)
            node.wait(timeout=30)
            spinner.close()
    text = log_path.read_text()
    assert node.returncode == 0, text
    odometry = recorder.get("odom")
    assert [m.header.frame_id for m in odometry] == ["odom"] * 3
    assert np.isclose(odometry[0].pose.pose.orientation.w, 1.0)
