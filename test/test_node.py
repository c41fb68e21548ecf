"""vo_node in this process, fed and recorded over DDS (a domain of its own)."""

import dataclasses
import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger
from vo_testkit import (
    INTRINSICS,
    PERIOD_NS,
    START_NS,
    Recorder,
    Spinner,
    StereoDriver,
    isolate_ros,
    poison_model,
    stereo_messages,
    texture_frames,
    tiny_model,
    wait_until,
)

from sganvo_ros.pose_file import read_poses
from sganvo_ros.ros.conversion import camera_to_base, extrinsic_matrix, pose_to_matrix, stamp_to_ns
from sganvo_ros.ros.node import VoNode, main
from sganvo_ros.ros.node_settings import NodeSettings, bag_topic_parameters
from sganvo_ros.vo.odometer import Odometer, OdometerConfig

pytestmark = pytest.mark.ros
isolate_ros()
FRAMES = texture_frames(12)
WAIT = 30.0


@pytest.fixture
def rig(checkpoint, tmp_path):
    """Start a vo_node with ``overrides``, a driver and a recorder; yield them."""
    spinners = []
    threads = torch.get_num_threads()  # vo_node sets it for the whole process

    def start(**overrides):
        spinner = Spinner()
        spinners.append(spinner)
        values = {
            "checkpoint": str(checkpoint),
            "status_period": 0.1,
            **bag_topic_parameters(),
            **overrides,
        }
        node = spinner.add(
            VoNode(
                context=spinner.context,
                parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
            )
        )
        harness = spinner.add(spinner_node(spinner, "harness"))
        driver = StereoDriver(harness)
        recorder = Recorder(harness)
        driver.wait_for_subscribers()
        return node, driver, recorder, harness, spinner

    yield start
    for spinner in spinners:
        spinner.close()
        assert not spinner.errors, spinner.errors
    torch.set_num_threads(threads)


def spinner_node(spinner, name):
    import rclpy

    return rclpy.create_node(name, context=spinner.context)


def send_and_wait(driver, recorder, frame_indices, stamps=None, **kwargs):
    """Send frames one at a time, each after the previous one's odometry came back."""
    for n, i in enumerate(frame_indices):
        before = recorder.count("odom")
        stamp = START_NS + i * PERIOD_NS if stamps is None else stamps[n]
        driver.send(*FRAMES[i], stamp, **kwargs)
        wait_until(lambda b=before: recorder.count("odom") > b, WAIT, f"odometry of frame {i}")


def send_and_wait_handled(node, driver, frame_indices):
    """Send frames one at a time, each after the node processed it or counted it as failed."""
    for i in frame_indices:
        status = node.status()
        before = status["processed"] + status["failed_frames"]
        driver.send(*FRAMES[i], START_NS + i * PERIOD_NS)

        def handled(b=before):
            status = node.status()
            return status["processed"] + status["failed_frames"] > b

        wait_until(handled, WAIT, f"vo_node to handle frame {i}")


def frames_accounted_for(status):
    """Pairs processed, failed or dropped by the worker: every pair ends in one of them."""
    return sum(
        status[k]
        for k in (
            "processed",
            "failed_frames",
            "dropped_busy",
            "dropped_no_camera_info",
            "dropped_duplicate_stamp",
            "dropped_reset",
        )
    )


def offline_base_poses(indices, reset_every=-1):
    odometer = Odometer(tiny_model(), OdometerConfig(reset_every=reset_every))
    t_base_cam = extrinsic_matrix([0.0, 0.0, 0.0], [-0.5, 0.5, -0.5, 0.5])
    poses = []
    for i in indices:
        left, right = FRAMES[i]
        estimate = odometer.step(left, right, INTRINSICS, START_NS + i * PERIOD_NS, 0.54)
        poses.append(camera_to_base(estimate.t_odom_cam, t_base_cam))
    return np.stack(poses)


@pytest.mark.parametrize("pipelined_network", [True, False])
def test_outputs_carry_the_left_stamp_and_match_the_offline_odometer(
    rig, tmp_path, pipelined_network
):
    node, driver, recorder, _, _ = rig(
        trajectory_file=str(tmp_path / "trajectory.txt"), pipelined_network=pipelined_network
    )
    assert len(node._threads) == (2 if pipelined_network else 1)
    assert node.odometer.config.stereo_beside_network is pipelined_network
    prepared, prepare_next = [], node.odometer.prepare_next
    node.odometer.prepare_next = lambda: prepared.append(prepare_next())
    send_and_wait(driver, recorder, range(5))
    # the next pair's network work that needs no new image ran between pairs, once each
    wait_until(lambda: len(prepared) == 5, WAIT, "the recurrence run ahead")
    wait_until(lambda: recorder.count("depth_info") >= 5, WAIT, "depth camera_info")
    odometry = recorder.get("odom")
    stamps = [START_NS + i * PERIOD_NS for i in range(5)]
    assert [stamp_to_ns(m.header.stamp) for m in odometry] == stamps
    assert {(m.header.frame_id, m.child_frame_id) for m in odometry} == {("odom", "base_link")}
    poses = np.stack([pose_to_matrix(m.pose.pose) for m in odometry])
    np.testing.assert_allclose(poses, offline_base_poses(range(5)), atol=1e-9)
    np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-12)
    covariance = np.asarray(odometry[-1].pose.covariance).reshape(6, 6)
    assert np.all(np.diag(covariance) > 0) and np.allclose(covariance, covariance.T)
    assert odometry[-1].twist.covariance[0] > 0

    path = recorder.get("path")[-1]
    assert len(path.poses) == 5 and stamp_to_ns(path.header.stamp) == stamps[-1]
    depth = recorder.get("depth")[-1]
    info = recorder.get("depth_info")[-1]
    assert (depth.encoding, depth.height, depth.width) == ("32FC1", 32, 96)
    assert depth.header.frame_id == info.header.frame_id == "camera_color_left"
    assert stamp_to_ns(depth.header.stamp) == stamp_to_ns(info.header.stamp) == stamps[-1]
    k = np.asarray(info.k).reshape(3, 3)
    # the default fit crops 144x48 (the network's 3:1) out of 160x48 from x = 8, then resizes
    scale = 96 / 144  # the crop's band, resized; the principal point moves as a pixel centre
    np.testing.assert_allclose(k[0], (INTRINSICS[0] - [0, 0, 8]) * scale + [0, 0, (scale - 1) / 2])
    np.testing.assert_allclose(k[1], INTRINSICS[1] * 32 / 48 + [0, 0, (32 / 48 - 1) / 2])

    wait_until(lambda: recorder.latest_status().get("processed") == "5", WAIT, "status")
    status = recorder.latest_status()
    assert status["pairs"] == "5" and status["dropped"] == "0"
    assert float(status["processing_ms_p95"]) > 0
    assert 0.0 < float(status["stereo_measured_fraction"]) <= 1.0

    node.close()  # what shutdown does: the trajectory file appears
    frames, camera_poses = read_poses(tmp_path / "trajectory.txt")
    assert list(frames) == list(range(5))
    t_base_cam = extrinsic_matrix([0.0, 0.0, 0.0], [-0.5, 0.5, -0.5, 0.5])
    np.testing.assert_allclose(
        [camera_to_base(p, t_base_cam) for p in camera_poses], poses, atol=1e-8
    )


def test_reset_service_and_a_stamp_going_back_restart_the_trajectory(rig):
    node, driver, recorder, harness, _ = rig()
    send_and_wait(driver, recorder, range(3))
    client = harness.create_client(Trigger, "/vo_node/reset")
    assert client.wait_for_service(timeout_sec=WAIT)
    future = client.call_async(Trigger.Request())
    wait_until(future.done, WAIT, "the reset service")
    assert future.result().success
    send_and_wait(driver, recorder, [3, 4])
    odometry = recorder.get("odom")
    np.testing.assert_allclose(pose_to_matrix(odometry[3].pose.pose), np.eye(4), atol=1e-12)
    np.testing.assert_allclose(
        [pose_to_matrix(m.pose.pose) for m in odometry[3:]],
        offline_base_poses([3, 4]),
        atol=1e-9,
    )
    assert len(recorder.get("path")[-1].poses) == 2

    # a bag loop: the stamps start over
    send_and_wait(driver, recorder, [0, 1], stamps=[START_NS, START_NS + PERIOD_NS])
    odometry = recorder.get("odom")
    np.testing.assert_allclose(
        [pose_to_matrix(m.pose.pose) for m in odometry[5:]], offline_base_poses([0, 1]), atol=1e-9
    )
    counters = node.status()
    assert counters["resets_service"] == 1 and counters["resets_stamp_backwards"] == 1


def test_a_reset_counts_the_pair_it_drops(rig):
    """Every pair is processed or counted: the one waiting at a reset is ``dropped_reset``."""
    node, driver, recorder, harness, _ = rig()
    finish, entered, release = node.odometer.finish, threading.Event(), threading.Event()

    def held_finish(*args, **kwargs):  # frame 0 stays in the odometer until released
        entered.set()
        release.wait(WAIT)
        return finish(*args, **kwargs)

    node.odometer.finish = held_finish
    client = harness.create_client(Trigger, "/vo_node/reset")
    assert client.wait_for_service(timeout_sec=WAIT)
    driver.send(*FRAMES[0], START_NS)
    wait_until(entered.is_set, WAIT, "the worker to take frame 0")
    driver.send(*FRAMES[1], START_NS + PERIOD_NS)
    wait_until(lambda: node.status()["pairs"] == 2, WAIT, "frame 1 to wait in the mailbox")
    future = client.call_async(Trigger.Request())
    time.sleep(0.3)  # the reset reaches the node and waits for frame 0 to leave the network
    release.set()
    wait_until(future.done, WAIT, "the reset service")
    wait_until(lambda: frames_accounted_for(node.status()) == 2, WAIT, "frames 0 and 1")
    before = node.status()["processed"]
    wait_until(lambda: recorder.count("odom") == before, WAIT, "the odometry before the reset")
    send_and_wait(driver, recorder, [2, 3])
    # a frame is counted just after it is published
    wait_until(lambda: node.status()["processed"] == before + 2, WAIT, "frames 2 and 3")
    status = node.status()
    assert status["pairs"] == frames_accounted_for(status) == 4, status
    assert status["processed"] + status["dropped_reset"] == 4, status
    np.testing.assert_allclose(
        [pose_to_matrix(m.pose.pose) for m in recorder.get("odom")[-2:]],
        offline_base_poses([2, 3]),
        atol=1e-9,
    )


@pytest.mark.parametrize(
    ("waiting_pairs", "processed", "dropped"), [(2, [0, 2, 3], 1), (1, [0, 3], 2)]
)
def test_a_slow_frame_delays_the_next_ones_until_the_mailbox_is_full(
    rig, waiting_pairs, processed, dropped
):
    """While frame 0 is in the network, frames 1 to 3 arrive: the newest ``waiting_pairs`` wait."""
    node, driver, recorder, _, _ = rig(waiting_pairs=waiting_pairs)
    begin, entered, release = node.odometer.begin, threading.Event(), threading.Event()
    stamps = []

    def held_begin(*args, **kwargs):  # frame 0 stays in the network until released
        entered.set()
        release.wait(WAIT)
        stamps.append(args[3])
        return begin(*args, **kwargs)

    node.odometer.begin = held_begin
    driver.send(*FRAMES[0], START_NS)
    wait_until(entered.is_set, WAIT, "the worker to take frame 0")
    for i in (1, 2, 3):
        driver.send(*FRAMES[i], START_NS + i * PERIOD_NS)
    wait_until(lambda: node.status()["pairs"] == 4, WAIT, "frames 1 to 3 to be paired")
    release.set()
    wait_until(lambda: frames_accounted_for(node.status()) == 4, WAIT, "frames 0 to 3")
    assert stamps == [START_NS + i * PERIOD_NS for i in processed]
    assert node.status()["dropped_busy"] == dropped


def test_a_failed_frame_publishes_nothing_and_is_counted(rig, tmp_path):
    node, driver, recorder, _, _ = rig(trajectory_file=str(tmp_path / "trajectory.txt"))
    poison_model(node.odometer.model, on_call=2)
    send_and_wait_handled(node, driver, range(5))
    wait_until(lambda: recorder.count("depth") == 4, WAIT, "depth of the good frames")
    odometry = recorder.get("odom")
    assert [stamp_to_ns(m.header.stamp) for m in odometry] == [
        START_NS + i * PERIOD_NS for i in (0, 1, 3, 4)
    ]
    poses = np.stack([pose_to_matrix(m.pose.pose) for m in odometry])
    assert all(np.isfinite(np.asarray(m.pose.covariance)).all() for m in odometry)
    # the frame after the failure goes on from the held pose, as if frame 2 never came
    np.testing.assert_allclose(poses, offline_base_poses([0, 1, 3, 4]), atol=1e-9)
    path = recorder.get("path")[-1]
    assert np.isfinite([pose_to_matrix(p.pose) for p in path.poses]).all()
    assert len(path.poses) == 4
    depths = [np.frombuffer(bytes(m.data), np.float32) for m in recorder.get("depth")]
    assert all(np.isfinite(d).all() for d in depths)

    wait_until(
        lambda: recorder.latest_status().get("failed_frames") == "1", WAIT, "the failure in status"
    )
    level = recorder.get("status")[-1].status[0].level
    assert level == DiagnosticStatus.WARN
    status = node.status()
    assert status["processed"] == 4 and status["internal_errors"] == 0
    assert status["pairs"] == frames_accounted_for(status) == 5

    node.close()
    frames, _ = read_poses(tmp_path / "trajectory.txt")
    assert list(frames) == [0, 1, 3, 4]


def test_a_camera_info_out_of_range_is_refused_and_the_last_good_one_kept(rig):
    node, driver, recorder, _, _ = rig()
    send_and_wait(driver, recorder, range(3))
    _, _, left_info, right_info = stereo_messages(*FRAMES[3], START_NS + 3 * PERIOD_NS)
    k = list(left_info.k)
    k[0] = 1e300  # finite in float64, inf in the network's float32
    left_info.k = k
    p = list(right_info.p)
    p[3] = -1e-300  # a baseline of 1e-302 m
    right_info.p = p
    driver.left_info.publish(left_info)
    driver.right_info.publish(right_info)
    wait_until(lambda: node.status()["bad_calibration"] == 2, WAIT, "both CameraInfos refused")
    send_and_wait(driver, recorder, [3, 4], with_info=False)
    np.testing.assert_allclose(
        [pose_to_matrix(m.pose.pose) for m in recorder.get("odom")],
        offline_base_poses(range(5)),
        atol=1e-9,
    )
    status = node.status()
    assert status["internal_errors"] == status["failed_frames"] == 0


def test_pairs_wait_for_camera_info(rig):
    node, driver, recorder, _, _ = rig()
    driver.send(*FRAMES[0], START_NS, with_info=False)
    wait_until(lambda: node.status()["pairs"] == 1, WAIT, "the first pair")
    assert recorder.count("odom") == 0
    _, _, left_info, right_info = stereo_messages(*FRAMES[0], START_NS)
    driver.left_info.publish(left_info)
    driver.right_info.publish(right_info)
    wait_until(lambda: recorder.count("odom") == 1, WAIT, "the parked pair's odometry")


def test_fallback_calibration_parameters_replace_camera_info(rig):
    fx, fy, cx, cy = INTRINSICS[0, 0], INTRINSICS[1, 1], INTRINSICS[0, 2], INTRINSICS[1, 2]
    node, driver, recorder, _, _ = rig(
        fallback_intrinsics=[fx, fy, cx, cy],
        fallback_baseline=0.54,
        publish_depth=False,
        path_max_length=2,
    )
    send_and_wait(driver, recorder, range(3), with_info=False)
    np.testing.assert_allclose(
        [pose_to_matrix(m.pose.pose) for m in recorder.get("odom")],
        offline_base_poses(range(3)),
        atol=1e-9,
    )
    assert recorder.count("depth") == 0
    path = recorder.get("path")[-1]
    assert [stamp_to_ns(p.header.stamp) for p in path.poses] == [
        START_NS + PERIOD_NS,
        START_NS + 2 * PERIOD_NS,
    ]


def test_depth_every_thins_the_depth_output(rig):
    node, driver, recorder, _, _ = rig(depth_every=2)
    send_and_wait(driver, recorder, range(5))
    wait_until(lambda: recorder.count("depth_info") == 3, WAIT, "depth of frames 0, 2, 4")
    assert [stamp_to_ns(m.header.stamp) for m in recorder.get("depth")] == [
        START_NS + i * PERIOD_NS for i in (0, 2, 4)
    ]


def test_missing_checkpoint_is_one_error_line(tmp_path, capfd):
    missing = tmp_path / "none.pt"
    assert main(["--ros-args", "-p", f"checkpoint:={missing}"]) == 2
    lines = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and f"checkpoint {missing} not found" in lines[0]


def test_a_damaged_checkpoint_is_one_error_line(tmp_path, capfd):
    damaged = tmp_path / "damaged.pt"
    damaged.write_bytes(b"not a checkpoint")
    assert main(["--ros-args", "-p", f"checkpoint:={damaged}"]) == 2
    lines = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and "damaged.pt" in lines[0]


def malformed_messages(rng, count, first_stamp_ns):
    """``count`` messages, each wrong in one way the node must survive, on distinct stamps.

    Stamps are 20 ms apart (twice the pairing tolerance), so no two lone images can pair.
    """
    from sensor_msgs.msg import Image

    good_left, good_right = FRAMES[0]
    height, width = good_left.shape[:2]
    out = []
    for k in range(count):
        stamp = first_stamp_ns + k * 20_000_000
        left_msg, right_msg, left_info, right_info = stereo_messages(good_left, good_right, stamp)
        side = rng.choice(["left", "right"])
        image = left_msg if side == "left" else right_msg
        kind = rng.choice(
            [
                "encoding",
                "float_image",
                "nonfinite",
                "zero_size",
                "short",
                "empty",
                "step",
                "huge",
                "size_mismatch",
                "lone",
                "bad_left_info",
                "bad_right_info",
            ]
        )
        if kind == "encoding":
            image.encoding = str(
                rng.choice(["yuv422", "16UC1", "bayer_rggb8", "32FC3", "", "jpeg"])
            )
        elif kind in ("float_image", "nonfinite"):
            values = rng.uniform(0.0, 50.0, (height, width)).astype(np.float32)
            if kind == "nonfinite":
                values.flat[rng.integers(values.size)] = rng.choice([np.nan, np.inf, -np.inf])
            image.encoding, image.step, image.data = "32FC1", 4 * width, values.tobytes()
        elif kind == "zero_size":
            image.height, image.width = (0, width) if rng.random() < 0.5 else (height, 0)
        elif kind == "short":
            image.data = bytes(image.data)[: int(rng.integers(1, image.step * height))]
        elif kind == "empty":
            image.data = b""
        elif kind == "step":
            image.step = int(rng.integers(0, 3 * width))
        elif kind == "huge":
            image.height, image.width = (
                int(rng.integers(10**5, 2**31)),
                int(rng.integers(1, 2**20)),
            )
            image.step = 3 * image.width
        elif kind == "size_mismatch":
            smaller = good_right[: height - 8, : width - 8].copy()
            if side == "left":
                out.append(("right", stereo_messages(good_left, smaller, stamp)[1]))
            else:
                out.append(("left", stereo_messages(smaller, good_right, stamp)[0]))
        elif kind == "bad_left_info":
            left_info.k = [0.0] * 9 if rng.random() < 0.5 else [np.nan] * 9
            out.append(("left_info", left_info))
            continue
        elif kind == "bad_right_info":
            right_info.p = [float(v) if i != 3 else 0.0 for i, v in enumerate(right_info.p)]
            out.append(("right_info", right_info))
            continue
        assert isinstance(image, Image)
        out.append((side, image))
    return out[:count]


def test_a_thousand_malformed_messages_change_nothing(rig):
    """The node survives them, and the valid frames after them give the same odometry."""
    node, driver, recorder, _, spinner = rig(qos_reliability="reliable", qos_depth=1000)
    send_and_wait(driver, recorder, range(3))
    garbage = malformed_messages(np.random.default_rng(6), 1000, START_NS + 3 * PERIOD_NS)
    assert len(garbage) == 1000
    received_before = sum(v for k, v in node.status().items() if k.startswith("received"))
    publishers = {
        "left": driver.left,
        "right": driver.right,
        "left_info": driver.left_info,
        "right_info": driver.right_info,
    }
    for key, msg in garbage:
        publishers[key].publish(msg)

    def all_received():
        status = node.status()
        return sum(v for k, v in status.items() if k.startswith("received")) == (
            received_before + 1000
        )

    wait_until(all_received, WAIT, "the node to receive the 1,000 malformed messages")
    later = [START_NS + (1000 + i) * PERIOD_NS for i in range(4)]
    send_and_wait(driver, recorder, range(3, 7), stamps=later)

    assert spinner.alive and not spinner.errors
    assert all(thread.is_alive() for thread in node._threads)
    odometry = recorder.get("odom")
    assert len(odometry) == 7
    np.testing.assert_allclose(
        [pose_to_matrix(m.pose.pose) for m in odometry], offline_base_poses(range(7)), atol=1e-9
    )
    status = node.status()
    assert status["processed"] == 7 and status["internal_errors"] == 0
    for counter in (
        "bad_encoding",
        "bad_buffer",
        "bad_size",
        "bad_nonfinite",
        "bad_calibration",
        "dropped_size_mismatch",
        "dropped_unpaired",
    ):
        assert status[counter] > 0, counter


@pytest.mark.parametrize(
    ("parameter", "words"),
    [
        ("pairing_tolerance:=fast", "parameter pairing_tolerance must be a float, got 'fast'"),
        ("publish_tf:=1", "parameter publish_tf must be a bool, got 1"),
        ("qos_reliability:=sometimes", "invalid vo_node parameter(s): qos_reliability"),
        ("base_to_camera_rotation:=[0.0, 0.0, 0.0, 0.0]", "not all zero"),
    ],
)
def test_bad_parameters_are_one_error_line(checkpoint, capfd, parameter, words):
    args = ["--ros-args", "-p", f"checkpoint:={checkpoint}", "-p", parameter]
    assert main(args) == 2
    lines = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and words in lines[0], lines


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("status_period", math.inf),
        ("log_period", math.nan),
        ("pairing_tolerance", math.inf),
        ("left_image_topic", "two words"),
        ("right_camera_info_topic", ""),
        ("fallback_intrinsics", [-1.0, 100.0, 80.0, 24.0]),
        ("fallback_intrinsics", [math.nan, 100.0, 80.0, 24.0]),
        ("fallback_intrinsics", [0.0, 0.0, 0.0, 1.0]),
        ("fallback_intrinsics", [100.0, 100.0, -1.0, 24.0]),
        ("fallback_baseline", 1e-300),
        ("fallback_baseline", math.inf),
        ("base_to_camera_translation", [0.0, math.nan, 0.0]),
        ("alignment_directions", "backwards"),
        ("network_precision", "float16"),
    ],
)
def test_invalid_settings_name_the_parameter(name, value):
    with pytest.raises(ValueError, match=f"invalid vo_node parameter\\(s\\): {name}="):
        NodeSettings(**{name: value})


def test_the_network_precision_reaches_the_odometer():
    assert NodeSettings().odometer_config().network_precision == "auto"
    settings = NodeSettings(network_precision="bfloat16")
    assert settings.odometer_config().network_precision == "bfloat16"


def test_fallback_intrinsics_are_unset_only_when_all_four_are_zero():
    assert NodeSettings().fallback_k is None
    k = NodeSettings(fallback_intrinsics=[100.0, 90.0, 0.0, 0.0]).fallback_k
    np.testing.assert_array_equal(k, [[100.0, 0.0, 0.0], [0.0, 90.0, 0.0], [0.0, 0.0, 1.0]])


def test_unknown_parameters_are_named_with_the_closest_real_one(checkpoint, tmp_path, capfd):
    import yaml

    parameters = {"checkpoint": str(checkpoint), "staus_period": 0.5, "zzz_unheard_of": 1}
    params_file = tmp_path / "vo_node.yaml"
    params_file.write_text(yaml.safe_dump({"/**": {"ros__parameters": parameters}}))
    spinner = Spinner()
    threads = torch.get_num_threads()
    try:
        node = spinner.add(
            VoNode(
                context=spinner.context, cli_args=["--ros-args", "--params-file", str(params_file)]
            )
        )
        assert node.settings.status_period == 1.0  # the misspelt value is not taken
    finally:
        spinner.close()
        torch.set_num_threads(threads)
    warnings = [
        line for line in capfd.readouterr().err.splitlines() if "unknown parameter" in line
    ]
    assert len(warnings) == 2, warnings
    assert "unknown parameter staus_period is ignored; did you mean status_period?" in warnings[0]
    assert warnings[1].endswith("unknown parameter zzz_unheard_of is ignored")


def test_integer_yaml_values_are_accepted_for_floats(rig):
    node, _, _, _, _ = rig(pairing_tolerance=1, fallback_intrinsics=[100, 100, 80, 24])
    assert node.settings.pairing_tolerance == 1.0
    assert node.settings.fallback_intrinsics == [100.0, 100.0, 80.0, 24.0]


def test_shipped_config_documents_every_parameter_with_its_default():
    import yaml

    config = Path(__file__).resolve().parents[1] / "config" / "vo_node.yaml"
    parameters = yaml.safe_load(config.read_text())["/**"]["ros__parameters"]
    kitti_inputs = dataclasses.replace(NodeSettings(), **bag_topic_parameters())
    assert NodeSettings.from_dict(parameters) == kitti_inputs
    assert set(parameters) == set(NodeSettings().to_dict())
