"""End-to-end ``vo_node`` throughput and latency over the DDS loop, beside the odometer alone.

A publisher in this process sends stereo frames (a synthetic drive, cycled) at a fixed rate
with header stamps taken from the wall clock at publish time; ``vo_node`` runs as its own
process (as deployed); a recorder here notes when each odometry message arrives. Latency is
``arrival - stamp``: decode, pairing, mailbox, network, publishing and both DDS hops. Frames
per second counts odometry messages over the time they span. The odometer-only figure is
``Odometer.step`` in this process with the node's torch thread count and the ``--set`` values
that are odometer settings too. Prints a markdown table.

    .venv/bin/python bench/node_latency.py [--checkpoint C] [--rates 10 30] [--frames 100] \
        [--size 1241x376] [--encoding mono8] [--large-images-profile] [--waiting-pairs 1] \
        [--pipelined-network false] [--set torch_threads=2]

``--size`` renders the drive at that size (KITTI's full 1241x376, say), ``--encoding`` sends
it as ``rgb8`` or ``mono8``, and ``--large-images-profile`` gives this process and
``vo_node`` ``config/fastdds_large_images.xml`` (README, "Big images over DDS").
``--waiting-pairs`` sets the node's mailbox and ``--pipelined-network`` whether its network
runs in a thread of its own (default: the node's own); ``--set NAME=VALUE`` sets any other
node parameter (the value read as YAML).

Each rate's row also says where the frames that gave no odometry went, from the node's own
counters (``/diagnostics``) over that rate's frames: images that never reached the node (the
transport), left images left without a right one (``dropped_unpaired``: pairing), pairs
pushed out of the node's mailbox while the worker was busy (``dropped_busy``: the odometer
too slow), and any other reason the node counted. The node's own processing time (network
and alignment, from ``/diagnostics``) is printed beside the latency: the rest is DDS, decoding,
pairing and waiting.

Without ``--checkpoint`` the shipped model is used, or (not installed yet) a randomly
initialised ``lite`` network, which takes the same time per frame.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import rclpy
import yaml
from machine import cpu_name, default_network_arithmetic
from rclpy.qos import QoSProfile
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from sganvo_ros.checkpoint import shipped_checkpoint
from sganvo_ros.data import StereoTopics, open_stereo_source
from sganvo_ros.ros.conversion import (
    array_to_image,
    intrinsics_to_camera_info,
    ns_to_stamp,
    stamp_to_ns,
)
from sganvo_ros.ros.demo import OutputRecorder, start_vo_node, stop_vo_node
from sganvo_ros.ros.node_settings import bag_topic_parameters
from sganvo_ros.ros.node_status import COUNTERS
from sganvo_ros.vo.odometer import OdometerConfig

LARGE_IMAGES_PROFILE = Path(__file__).resolve().parents[1] / "config/fastdds_large_images.xml"


def _parameter(text: str) -> tuple[str, object]:
    """``NAME=VALUE`` -> ``(NAME, VALUE read as YAML)``."""
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise SystemExit(f"--set wants NAME=VALUE, got {text!r}")
    return name, yaml.safe_load(value)


def _checkpoint(path: str, work: Path) -> tuple[Path, str]:
    if path:
        return Path(path), path
    if shipped_checkpoint().is_file():
        return shipped_checkpoint(), "shipped model"
    from sganvo_ros.checkpoint import save_checkpoint
    from sganvo_ros.model import SGANVO, SGANVOConfig

    config = SGANVOConfig.preset("lite")
    save_checkpoint(work / "lite.pt", config, SGANVO(config).state_dict())
    return work / "lite.pt", "lite preset, random weights"


class StereoSender:
    """Publishes a frame's four messages, stamped now."""

    def __init__(self, node, frames, encoding: str = "rgb8") -> None:
        topics = StereoTopics()
        self.encoding = encoding
        qos = QoSProfile(depth=10)
        self.node = node
        self.publishers = [
            node.create_publisher(t, name, qos)
            for t, name in (
                (CameraInfo, topics.left_info),
                (CameraInfo, topics.right_info),
                (Image, topics.left_image),
                (Image, topics.right_image),
            )
        ]
        self.frames = frames

    def wait_for_node(self, timeout_s: float = 60.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not all(p.get_subscription_count() for p in self.publishers):
            if time.monotonic() > deadline:
                raise TimeoutError("vo_node did not subscribe")
            time.sleep(0.02)

    def send(self, i: int) -> int:
        frame = self.frames[i % len(self.frames)]
        stamp_ns = time.time_ns()
        left_header = Header(stamp=ns_to_stamp(stamp_ns), frame_id="camera_color_left")
        right_header = Header(stamp=ns_to_stamp(stamp_ns), frame_id="camera_color_right")
        height, width = frame.left.shape[:2]
        left_info = intrinsics_to_camera_info(frame.intrinsics, width, height, left_header)
        right_info = intrinsics_to_camera_info(frame.intrinsics, width, height, right_header)
        p = list(right_info.p)
        p[3] = -frame.intrinsics[0, 0] * frame.baseline
        right_info.p = p
        for publisher, msg in zip(
            self.publishers,
            (
                left_info,
                right_info,
                self._image(frame.left, left_header),
                self._image(frame.right, right_header),
            ),
            strict=True,
        ):
            publisher.publish(msg)
        return stamp_ns

    def _image(self, rgb: np.ndarray, header: Header) -> Image:
        if self.encoding == "mono8":
            return array_to_image(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), "mono8", header)
        return array_to_image(rgb, "rgb8", header)


def _counters(recorder) -> dict[str, int]:
    """Return the node's counters from the first status it publishes after this call."""
    seen = recorder.count("status")
    recorder.wait(lambda: recorder.count("status") > seen, 10.0, "a vo_node status")
    return {k: int(v) for k, v in recorder.status().items() if k in COUNTERS}


def losses(sent: int, before: dict[str, int], after: dict[str, int]) -> dict[str, int]:
    """Where the frames sent between two counter snapshots went, when not processed.

    ``transport``: left or right images that never reached the node; then each counter of
    thrown-away input that rose (``dropped_busy``, ``dropped_unpaired``, ...), by name.
    """
    rose = {k: after[k] - before.get(k, 0) for k in after}
    arrived = min(rose["received_left"], rose["received_right"])
    where = {"transport": max(0, sent - arrived)}
    thrown_away = ("dropped_", "bad_", "failed_frames")
    where.update({name: n for name, n in rose.items() if n and name.startswith(thrown_away)})
    return where


def measure_node(sender, recorder, rate_hz: float, count: int) -> dict:
    """Send ``count`` frames at ``rate_hz``; return throughput, latency and drops."""
    counters_before = _counters(recorder)
    before = recorder.count("odom")
    sent: set[int] = set()
    start = time.monotonic()
    for i in range(count):
        target = start + i / rate_hz
        time.sleep(max(0.0, target - time.monotonic()))
        sent.add(sender.send(i))
    deadline = time.monotonic() + 10.0
    while recorder.count("odom") - before < count and time.monotonic() < deadline:
        time.sleep(0.05)  # the last frames may still be in the network
    received = [
        r for r in recorder.get("odom")[before:] if stamp_to_ns(r.msg.header.stamp) in sent
    ]
    latency_ms = np.array(
        [r.wall_s * 1e3 - stamp_to_ns(r.msg.header.stamp) * 1e-6 for r in received]
    )
    span = received[-1].wall_s - received[0].wall_s if len(received) > 1 else float("nan")
    return {
        "rate": rate_hz,
        "sent": count,
        "received": len(received),
        "fps": (len(received) - 1) / span,
        "p50": float(np.percentile(latency_ms, 50)),
        "p95": float(np.percentile(latency_ms, 95)),
        "lost": losses(count, counters_before, _counters(recorder)),
    }


def odometer_config(overrides: dict[str, Any]) -> OdometerConfig:
    """Return the default ``OdometerConfig`` with the ``--set`` values that are its fields."""
    fields = {f.name for f in dataclasses.fields(OdometerConfig)}
    return OdometerConfig(**{k: v for k, v in overrides.items() if k in fields})


def measure_odometer(
    checkpoint: Path, frames, threads: int, overrides: dict[str, Any]
) -> tuple[float, float]:
    """``Odometer.step`` alone, under :func:`odometer_config` of the ``--set`` values."""
    import torch

    from sganvo_ros.vo.odometer import Odometer

    torch.set_num_threads(threads)
    odometer = Odometer.from_checkpoint(checkpoint, config=odometer_config(overrides))
    times = []
    for i in range(60):
        frame = frames[i % len(frames)]
        start = time.perf_counter()
        odometer.step(
            frame.left, frame.right, frame.intrinsics, (i + 1) * 100_000_000, frame.baseline
        )
        times.append(time.perf_counter() - start)
    times_ms = np.array(times[10:]) * 1e3
    return float(times_ms.mean()), float(np.percentile(times_ms, 95))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default="", help="default: the shipped model")
    parser.add_argument("--rates", type=float, nargs="+", default=[10.0, 30.0], help="Hz")
    parser.add_argument("--frames", type=int, default=100, help="frames sent per rate")
    parser.add_argument("--size", default="416x128", help="camera WIDTHxHEIGHT")
    parser.add_argument("--encoding", choices=("rgb8", "mono8"), default="rgb8")
    parser.add_argument(
        "--large-images-profile",
        action="store_true",
        help="Fast DDS with config/fastdds_large_images.xml here and in vo_node",
    )
    parser.add_argument(
        "--waiting-pairs", type=int, default=None, help="vo_node's waiting_pairs (its default)"
    )
    parser.add_argument(
        "--pipelined-network",
        choices=("true", "false"),
        default=None,
        help="vo_node's pipelined_network (its default)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="another vo_node parameter (repeatable), e.g. torch_threads=2",
    )
    args = parser.parse_args(argv)
    overrides = dict(_parameter(text) for text in args.set)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if args.large_images_profile:  # before this process's DDS participant starts
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(LARGE_IMAGES_PROFILE)
    from sganvo_ros.data.synth import parse_size, synthesize

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        checkpoint, label = _checkpoint(args.checkpoint, work)
        synthesize(work / "kitti", "00", 20, parse_size(args.size), 0)
        frames = list(open_stereo_source(work / "kitti", "00"))
        recorder = OutputRecorder()
        parameters = {"checkpoint": checkpoint, "status_period": 1.0, **bag_topic_parameters()}
        if args.waiting_pairs is not None:
            parameters["waiting_pairs"] = args.waiting_pairs
        if args.pipelined_network is not None:
            parameters["pipelined_network"] = args.pipelined_network == "true"
        parameters.update(overrides)
        node = start_vo_node(parameters, work / "node.log")
        try:
            sender = StereoSender(
                rclpy.create_node("bench_sender", context=recorder.context), frames, args.encoding
            )
            sender.wait_for_node()
            measure_node(sender, recorder, 10.0, 20)  # warm-up: first steps are slower
            results = [measure_node(sender, recorder, r, args.frames) for r in args.rates]
            node_status = recorder.status()
        finally:
            stop_vo_node(node)
            recorder.close()
        # vo_node's torch_threads (0: all cores but one)
        threads = int(overrides.get("torch_threads", 0)) or max(1, (os.cpu_count() or 1) - 1)
        odometer_mean, odometer_p95 = measure_odometer(checkpoint, frames, threads, overrides)
    machine = f"{cpu_name()}, {os.cpu_count()} cores, {default_network_arithmetic()}"
    transport = "fastdds_large_images.xml" if args.large_images_profile else "Fast DDS defaults"
    waiting = "" if args.waiting_pairs is None else f", waiting_pairs {args.waiting_pairs}"
    if args.pipelined_network is not None:
        waiting += f", pipelined_network {args.pipelined_network}"
    waiting += "".join(f", {name} {value}" for name, value in overrides.items())
    print(
        f"vo_node over DDS, {args.size} {args.encoding} stereo, {transport}{waiting}, {label}, "
        f"on {machine}\n"
    )
    print("| input rate | sent | received | frames/s | latency p50 | latency p95 | lost where |")
    print("|---:|---:|---:|---:|---:|---:|---|")
    for r in results:
        where = ", ".join(f"{k} {v}" for k, v in r["lost"].items() if v) or "none"
        print(
            f"| {r['rate']:.0f} Hz | {r['sent']} | {r['received']} | {r['fps']:.1f} "
            f"| {r['p50']:.1f} ms | {r['p95']:.1f} ms | {where} |"
        )
    print(
        f"\nvo_node's own processing (network and alignment, its last 200 frames): "
        f"{float(node_status['processing_ms_mean']):.1f} ms mean, "
        f"{float(node_status['processing_ms_p95']):.1f} ms p95"
    )
    print(
        f"odometer alone ({threads} torch thread{'s' if threads > 1 else ''}): "
        f"{odometer_mean:.1f} ms mean, {odometer_p95:.1f} ms p95 per frame "
        f"({1e3 / odometer_mean:.1f} frames/s)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
