"""Shared helpers of the odometer and ROS tests: a tiny checkpoint, frames, isolation, waits.

ROS tests call :func:`isolate_ros` at import time: a ``ROS_DOMAIN_ID`` unique to this test
process and localhost-only discovery, so parallel runs and other machines never cross-talk.
"""

from __future__ import annotations

import os
import struct
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from sganvo_ros.checkpoint import save_checkpoint
from sganvo_ros.model import SGANVO, SGANVOConfig

# A few thousand weights: every test runs it on two shared cores in milliseconds.
TINY_CONFIG = SGANVOConfig(
    height=32,
    width=96,
    window=3,
    num_layers=1,
    r0_channels=4,
    a_channels_base=4,
    r_channels_base=4,
    depth_encoder_channels=(4, 8, 8),
    depth_decoder_channels=(4, 4),
    subpixel_channels=(4, 4),
    pose_channels=(4, 8, 8),
    pose_fc_channels=(16,),
)
IMAGE_HEIGHT, IMAGE_WIDTH = 48, 160
INTRINSICS = np.array([[120.0, 0.0, 80.0], [0.0, 120.0, 24.0], [0.0, 0.0, 1.0]])
BASELINE = 0.54
PERIOD_NS = 100_000_000  # 10 Hz
START_NS = 1_600_000_000 * 1_000_000_000


def tiny_model(seed: int = 0) -> SGANVO:
    torch.manual_seed(seed)
    return SGANVO(TINY_CONFIG).eval()


def make_checkpoint(path: Path, seed: int = 0) -> Path:
    save_checkpoint(path, TINY_CONFIG, tiny_model(seed).state_dict())
    return path


def poison_model(model: SGANVO, on_call: int) -> None:
    """Make the ``on_call``-th ``model.generate`` (from 0) give a NaN motion, as bad weights do.

    ``generate`` is the part of a network step the odometer reads a frame's motion from.
    """
    generate, calls = model.generate, {"n": 0}

    def poisoned(*args, **kwargs):
        out = generate(*args, **kwargs)
        calls["n"] += 1
        if calls["n"] - 1 == on_call:
            out.t_prev_cur.fill_(float("nan"))
        return out

    model.generate = poisoned


def texture_frames(count: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(left, right)`` uint8 RGB pairs of a random texture panning 2 px a frame.

    The right view is the left one seen 4 px further on: a stereo disparity of 4 px.
    """
    rng = np.random.default_rng(seed)
    world = rng.integers(0, 256, (IMAGE_HEIGHT, IMAGE_WIDTH + 2 * count + 4, 3), np.uint8)
    frames = []
    for i in range(count):
        left = world[:, 2 * i : 2 * i + IMAGE_WIDTH]
        right = world[:, 2 * i + 4 : 2 * i + 4 + IMAGE_WIDTH]
        frames.append((np.ascontiguousarray(left), np.ascontiguousarray(right)))
    return frames


def isolate_ros() -> int:
    """Give this process its own DDS domain on localhost; return the domain id."""
    domain = 1 + os.getpid() % 100
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    return domain


def wait_until(condition: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``condition`` until true; fail naming ``what`` after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(0.01)


class Spinner:
    """An rclpy context with its own executor thread, shut down in the right order."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []
        self._spinning = threading.Event()
        self._spinning.set()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self.errors: list[BaseException] = []
        self._thread.start()

    def _spin(self) -> None:
        """Spin until :meth:`close` asks it to stop; the executor is shut down only after.

        Shutting the executor down while this thread waits in it races with that wait (the
        executor's guard condition is destroyed under it), so the loop stops first.
        """
        from rclpy.executors import ExternalShutdownException

        try:
            while self._spinning.is_set():
                self.executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass
        except BaseException as err:  # a callback raised: the test must see it
            self.errors.append(err)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def close(self) -> None:
        import rclpy

        self._spinning.clear()
        self._thread.join(timeout=10)
        self.executor.shutdown()
        for node in self.nodes:
            if hasattr(node, "close"):
                node.close()
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def stereo_messages(left, right, stamp_ns, intrinsics=INTRINSICS, baseline=BASELINE):
    """Build the ``(left, right)`` Images and CameraInfos of one frame as rclpy messages."""
    from std_msgs.msg import Header

    from sganvo_ros.ros.conversion import array_to_image, intrinsics_to_camera_info, ns_to_stamp

    stamp = ns_to_stamp(stamp_ns)
    left_header = Header(stamp=stamp, frame_id="camera_color_left")
    right_header = Header(stamp=stamp, frame_id="camera_color_right")
    height, width = left.shape[:2]
    left_info = intrinsics_to_camera_info(intrinsics, width, height, left_header)
    right_info = intrinsics_to_camera_info(intrinsics, width, height, right_header)
    p = np.asarray(right_info.p).copy()
    p[3] = -intrinsics[0, 0] * baseline
    right_info.p = p.tolist()
    return (
        array_to_image(left, "rgb8", left_header),
        array_to_image(right, "rgb8", right_header),
        left_info,
        right_info,
    )


def bag_topic_arguments() -> list[str]:
    """``-p`` arguments that point a ``vo_node`` process at the bag topics StereoDriver uses."""
    from sganvo_ros.ros.node_settings import bag_topic_parameters

    arguments = []
    for name, topic in bag_topic_parameters().items():
        arguments += ["-p", f"{name}:={topic}"]
    return arguments


class StereoDriver:
    """Reliable publishers on the DESIGN stereo topics, for tests that feed a node."""

    def __init__(self, node) -> None:
        from rclpy.qos import QoSProfile
        from sensor_msgs.msg import CameraInfo, Image

        from sganvo_ros.data.topics import StereoTopics

        topics = StereoTopics()
        qos = QoSProfile(depth=1000)
        self.left = node.create_publisher(Image, topics.left_image, qos)
        self.right = node.create_publisher(Image, topics.right_image, qos)
        self.left_info = node.create_publisher(CameraInfo, topics.left_info, qos)
        self.right_info = node.create_publisher(CameraInfo, topics.right_info, qos)

    def wait_for_subscribers(self, timeout: float = 20.0) -> None:
        publishers = (self.left, self.right, self.left_info, self.right_info)
        wait_until(
            lambda: all(p.get_subscription_count() > 0 for p in publishers),
            timeout,
            "vo_node to subscribe to the stereo topics",
        )

    def send(self, left, right, stamp_ns, with_info: bool = True, **calibration) -> None:
        left_msg, right_msg, left_info, right_info = stereo_messages(
            left, right, stamp_ns, **calibration
        )
        if with_info:
            self.left_info.publish(left_info)
            self.right_info.publish(right_info)
        self.left.publish(left_msg)
        self.right.publish(right_msg)


class Recorder:
    """Collects what ``vo_node`` publishes (reliable subscriptions, thread-safe lists)."""

    def __init__(self, node) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry, Path
        from rclpy.qos import QoSProfile
        from sensor_msgs.msg import CameraInfo, Image

        self._lock = threading.Lock()
        self.messages: dict[str, list] = {
            "odom": [],
            "path": [],
            "depth": [],
            "depth_info": [],
            "status": [],
        }
        qos = QoSProfile(depth=1000)
        for key, msg_type, topic in (
            ("odom", Odometry, "/odom"),
            ("path", Path, "/path"),
            ("depth", Image, "/depth/image"),
            ("depth_info", CameraInfo, "/depth/camera_info"),
            ("status", DiagnosticArray, "/diagnostics"),
        ):
            node.create_subscription(msg_type, topic, self._keeper(key), qos)

    def _keeper(self, key: str):
        def keep(msg) -> None:
            with self._lock:
                self.messages[key].append(msg)

        return keep

    def count(self, key: str) -> int:
        with self._lock:
            return len(self.messages[key])

    def get(self, key: str) -> list:
        with self._lock:
            return list(self.messages[key])

    def latest_status(self) -> dict[str, str]:
        """Return the key-values of the latest ``/diagnostics`` status (empty before one)."""
        statuses = self.get("status")
        if not statuses:
            return {}
        return {kv.key: kv.value for kv in statuses[-1].status[0].values}

    def latest_health(self):
        """Return the latest ``DiagnosticStatus`` (level, name, message, hardware_id) or None."""
        statuses = self.get("status")
        return statuses[-1].status[0] if statuses else None


def write_texture_bag(path: Path, count: int, storage: str = "mcap") -> Path:
    """Write a 10 Hz stereo bag of :func:`texture_frames` (DESIGN topics, identity poses)."""
    from sganvo_ros.data.frame import StereoFrame
    from sganvo_ros.data.kitti2bag import write_stereo_bag

    frames = [
        StereoFrame(left, right, INTRINSICS, BASELINE, START_NS + i * PERIOD_NS, np.eye(4), i)
        for i, (left, right) in enumerate(texture_frames(count))
    ]
    right_projection = np.hstack([INTRINSICS, np.zeros((3, 1))])
    right_projection[0, 3] = -INTRINSICS[0, 0] * BASELINE
    write_stereo_bag(path, frames, right_projection, storage=storage)
    return path


def synthetic_drive(root: Path, count: int, seed: int = 0) -> Path:
    """Render ``count`` frames of ``sganvo-synth``'s drive as KITTI sequence 00 under ``root``."""
    from sganvo_ros.data.synth import synthesize

    synthesize(root, "00", count, (IMAGE_WIDTH, IMAGE_HEIGHT), seed)
    return root


def synthetic_bag(path: Path, count: int, seed: int = 0) -> Path:
    """Render a synthetic drive and convert it with ``sganvo-kitti2bag``: the DESIGN topics."""
    from sganvo_ros.data.kitti2bag import convert

    root = synthetic_drive(path.with_name(path.name + "_kitti"), count, seed)
    convert(root, "00", path)
    return path


MCAP_CHUNK = 0x06
MCAP_CHUNK_CRC_OFFSET = 9 + 24  # opcode, length, start and end time, uncompressed size


def damaged_bag(path: Path, frames: int = 25) -> Path:
    """Write an MCAP bag of two chunks whose second fails its checksum: damaged mid-way."""
    bag = write_texture_bag(path, frames)
    file = bag / f"{bag.name}.mcap"
    data = bytearray(file.read_bytes())
    chunks, position = [], 8
    while position < len(data) - 8:
        (length,) = struct.unpack_from("<Q", data, position + 1)
        if data[position] == MCAP_CHUNK:
            chunks.append(position)
        position += 9 + length
    assert len(chunks) >= 2, "the bag must span two chunks to be damaged part-way"
    struct.pack_into("<I", data, chunks[1] + MCAP_CHUNK_CRC_OFFSET, 0xDEADBEEF)
    file.write_bytes(bytes(data))
    return bag


class NodeRig:
    """In-process ``vo_node``s on the bag topics, each with a StereoDriver and a Recorder."""

    def __init__(self, checkpoint: Path) -> None:
        self.checkpoint = checkpoint
        self._spinners: list[Spinner] = []
        self._threads = torch.get_num_threads()  # vo_node sets it for the whole process

    def start(self, node_kwargs: dict | None = None, **overrides):
        """Start a node with parameter ``overrides``; return ``(node, driver, recorder)``."""
        import rclpy
        from rclpy.parameter import Parameter

        from sganvo_ros.ros.node import VoNode
        from sganvo_ros.ros.node_settings import bag_topic_parameters

        spinner = Spinner()
        self._spinners.append(spinner)
        values = {
            "checkpoint": str(self.checkpoint),
            "status_period": 0.1,
            **bag_topic_parameters(),
            **overrides,
        }
        node = spinner.add(
            VoNode(
                context=spinner.context,
                parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
                **(node_kwargs or {}),
            )
        )
        harness = spinner.add(rclpy.create_node("harness", context=spinner.context))
        driver = StereoDriver(harness)
        recorder = Recorder(harness)
        driver.wait_for_subscribers()
        return node, driver, recorder

    def close(self) -> None:
        for spinner in self._spinners:
            spinner.close()
            assert not spinner.errors, spinner.errors
        torch.set_num_threads(self._threads)


def send_and_wait(driver, recorder, frames, first_index: int = 0, timeout: float = 30.0):
    """Send stereo ``frames`` (index ``first_index`` on), each after its odometry came back."""
    for i, (left, right) in enumerate(frames, start=first_index):
        before = recorder.count("odom")
        driver.send(left, right, START_NS + i * PERIOD_NS)
        wait_until(lambda b=before: recorder.count("odom") > b, timeout, f"odometry of frame {i}")
