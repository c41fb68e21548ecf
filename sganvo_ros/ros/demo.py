"""``python -m sganvo_ros.ros.demo`` (``make demo``): the whole pipeline on a synthetic drive.

Steps, each what a user would run by hand: ``sganvo-synth`` renders a stereo drive as a
KITTI sequence, ``sganvo-kitti2bag`` turns it into a bag, ``vo_node`` starts as its own
process with the shipped model (or ``--checkpoint``), ``sganvo-play`` replays the bag into
it at the recorded rate, and this process records the node's outputs over DDS. When the
bag is done the node is stopped, which writes its KITTI-format trajectory; that is scored
against the drive's ground truth with the ``sganvo-eval`` metrics. ``--out`` receives
``trajectory.txt``, ``gt.txt``, ``metrics.json``, ``trajectory.png``, ``depth_NNNNNN.png``
(left image above the colour-mapped depth) and ``work/`` (the KITTI folder, the bag and
the node's log), and a short summary is printed.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from matplotlib import colormaps
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Image

from sganvo_ros.checkpoint import resolve_checkpoint
from sganvo_ros.data import DataError, KittiSequence, StereoTopics
from sganvo_ros.data.kitti import seconds_to_ns
from sganvo_ros.evaluate.depth import DepthEvalConfig, DepthEvaluation, evaluate_depth_map
from sganvo_ros.evaluate.plots import plot_top_view
from sganvo_ros.evaluate.run import score_odometry, summary_table, write_trajectory
from sganvo_ros.pose_file import read_poses
from sganvo_ros.ros.conversion import image_to_array, stamp_to_ns
from sganvo_ros.ros.node_settings import bag_topic_parameters
from sganvo_ros.vo.network_input import InputFit, cropped

LOG = logging.getLogger("sganvo_ros.ros.demo")
DEPTH_PNGS = 4


@dataclass
class Received:
    """One message as it arrived: the receive time (``time.time()``) and the message."""

    wall_s: float
    msg: object


class OutputRecorder:
    """Records ``vo_node``'s odometry, depth and status in a background executor.

    Used by the demo and the node benchmark; reliable subscriptions, so what the node
    publishes is what is recorded.
    """

    def __init__(self, depth: bool = True) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("sganvo_recorder", context=self.context)
        self._lock = threading.Lock()
        self.received: dict[str, list[Received]] = {"odom": [], "depth": [], "status": []}
        qos = QoSProfile(depth=1000)
        self.node.create_subscription(Odometry, "/odom", self._keeper("odom"), qos)
        if depth:
            self.node.create_subscription(Image, "/depth/image", self._keeper("depth"), qos)
        self.node.create_subscription(
            DiagnosticArray, "/diagnostics", self._keeper("status"), qos
        )
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except ExternalShutdownException:
            pass

    def _keeper(self, key: str):
        def keep(msg) -> None:
            with self._lock:
                self.received[key].append(Received(time.time(), msg))

        return keep

    def count(self, key: str) -> int:
        with self._lock:
            return len(self.received[key])

    def get(self, key: str) -> list[Received]:
        with self._lock:
            return list(self.received[key])

    def status(self) -> dict[str, str]:
        """Return the latest ``/diagnostics`` key-values (empty before the first)."""
        statuses = self.get("status")
        if not statuses:
            return {}
        return {kv.key: kv.value for kv in statuses[-1].msg.status[0].values}

    def wait(self, condition, timeout_s: float, what: str) -> None:
        """Poll ``condition`` until true, or raise TimeoutError naming ``what``."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout_s:.0f} s waiting for {what}")
            time.sleep(0.02)

    def close(self) -> None:
        self._executor.shutdown()
        self._thread.join(timeout=10)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def start_vo_node(parameters: dict[str, object], log: Path) -> subprocess.Popen:
    """Start ``vo_node`` as its own process (its output goes to ``log``)."""
    command = [sys.executable, "-m", "sganvo_ros.ros.node", "--ros-args"]
    for name, value in parameters.items():
        command += ["-p", f"{name}:={value}"]
    with log.open("w") as stream:
        return subprocess.Popen(command, stdout=stream, stderr=subprocess.STDOUT)


def stop_vo_node(
    process: subprocess.Popen, timeout_s: float = 30.0, signum: int = signal.SIGINT
) -> int:
    """Stop it as Ctrl-C (or ``signum``) does: it writes its trajectory file on the way out."""
    if process.poll() is None:
        process.send_signal(signum)
    try:
        return process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        return process.wait()


def depth_preview(left: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Left image above its colour-mapped inverse depth (BGR, for ``cv2.imwrite``)."""
    height, width = depth.shape
    image = cv2.resize(left, (width, height), interpolation=cv2.INTER_AREA)
    inverse = 1.0 / np.maximum(depth, 1e-3)
    low, high = np.percentile(inverse, [2, 98])
    scaled = np.clip((inverse - low) / max(high - low, 1e-9), 0.0, 1.0)
    coloured = (colormaps["magma"](scaled)[:, :, :3] * 255).astype(np.uint8)
    return cv2.cvtColor(np.vstack([image, coloured]), cv2.COLOR_RGB2BGR)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m sganvo_ros.ros.demo", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--out", type=Path, default=Path("demo_out"), help="output folder")
    parser.add_argument(
        "--checkpoint", default="", help="model checkpoint (default: the shipped model)"
    )
    parser.add_argument("--frames", type=int, default=100, help="frames of the drive (10 Hz)")
    parser.add_argument("--size", default="416x128", help="rendered WIDTHxHEIGHT")
    parser.add_argument("--seed", type=int, default=0, help="seed of the drive")
    parser.add_argument("--rate", type=float, default=1.0, help="replay speed factor")
    return parser


def _render(out: Path, frames: int, size: str, seed: int) -> tuple[Path, Path]:
    from sganvo_ros.data.kitti2bag import convert
    from sganvo_ros.data.synth import parse_size, synthesize

    work = out / "work"
    kitti, bag = work / "kitti", work / "bag"
    if kitti.exists() or bag.exists():
        raise DataError(f"{work}: already holds a drive; remove it or pick another --out")
    synthesize(kitti, "00", frames, parse_size(size), seed)
    convert(kitti, "00", bag)
    return kitti, bag


def run_demo(args: argparse.Namespace) -> dict:
    """Run every step; return the report that was written to ``metrics.json``."""
    from sganvo_ros.ros.play import main as play_main

    checkpoint = resolve_checkpoint(args.checkpoint)  # before minutes of rendering
    out: Path = args.out
    LOG.info("1/4 rendering %d frames of a synthetic drive and writing its bag", args.frames)
    kitti, bag = _render(out, args.frames, args.size, args.seed)
    sequence = KittiSequence(kitti, "00")
    index_of_stamp = {seconds_to_ns(t): i for i, t in enumerate(sequence.times)}
    trajectory = out / "trajectory.txt"
    trajectory.unlink(missing_ok=True)
    LOG.info("2/4 starting vo_node with %s", checkpoint)
    recorder = OutputRecorder()
    node = start_vo_node(
        {
            "checkpoint": checkpoint,
            "trajectory_file": trajectory,
            "status_period": 0.5,
            # every frame of the bag must reach the node, for its index to match the truth
            "qos_reliability": "reliable",
            "qos_depth": 10,
            **bag_topic_parameters(),
        },
        out / "work" / "vo_node.log",
    )
    try:
        recorder.wait(
            lambda: recorder.count("status") > 0 or node.poll() is not None, 120, "vo_node"
        )
        if node.poll() is not None:
            log = (out / "work" / "vo_node.log").read_text().strip().splitlines()
            raise RuntimeError(f"vo_node exited: {log[-1] if log else 'no output'}")
        LOG.info("3/4 replaying %s into vo_node", bag)
        topics = StereoTopics()
        played = play_main(
            [str(bag), "--rate", str(args.rate), "--wait-for-subscribers", "60", "--topics"]
            + [topics.left_image, topics.right_image, topics.left_info, topics.right_info]
        )
        if played != 0:
            raise RuntimeError("sganvo-play failed")

        def settled() -> bool:
            status = recorder.status()
            handled = sum(int(status.get(k, 0)) for k in ("processed", "dropped", "failed_frames"))
            return handled >= len(sequence)

        recorder.wait(settled, 60, "vo_node to finish the bag")
        status = recorder.status()
    finally:
        stop_vo_node(node)
        recorder.close()
    LOG.info("4/4 scoring the trajectory against the ground truth")
    return _score(out, sequence, index_of_stamp, trajectory, recorder, status, checkpoint)


def _score(out, sequence, index_of_stamp, trajectory, recorder, status, checkpoint) -> dict:
    if not trajectory.is_file():
        raise RuntimeError(f"vo_node wrote no {trajectory}; see {out / 'work' / 'vo_node.log'}")
    frames, poses = read_poses(trajectory)
    gt_frames = np.arange(len(sequence))
    write_trajectory(out / "gt.txt", gt_frames, sequence.poses)
    evaluation = score_odometry(frames, poses, gt_frames, sequence.poses, "none", "demo")
    plot_top_view(
        out / "trajectory.png",
        evaluation.gt_positions,
        evaluation.est_positions,
        "vo_node on the synthetic drive (no alignment)",
    )
    depth_config = DepthEvalConfig()
    depth_scores = DepthEvaluation(depth_config)
    depth_messages = recorder.get("depth")
    previews = {round(i * (len(depth_messages) - 1) / (DEPTH_PNGS - 1)) for i in range(DEPTH_PNGS)}
    for n, received in enumerate(depth_messages):
        index = index_of_stamp[stamp_to_ns(received.msg.header.stamp)]
        depth = image_to_array(received.msg, "/depth/image")
        gt_depth = sequence.depth(index)
        if gt_depth is not None:  # the part of the image the node's default crop kept
            fit = InputFit.choose(gt_depth.shape[::-1], depth.shape[::-1], "crop")
            gt_depth = cropped(gt_depth, fit.crop)
        scored = None if gt_depth is None else evaluate_depth_map(gt_depth, depth, depth_config)
        if scored is not None:
            depth_scores.images.append(scored)
        if n in previews:
            preview = depth_preview(sequence.frame(index).left, depth)
            cv2.imwrite(str(out / f"depth_{index:06d}.png"), preview)
    report = {
        "checkpoint": str(checkpoint),
        "frames": len(sequence),
        "failed_frames": int(status["failed_frames"]),
        "vo_node": status,
        "odometry": evaluation.to_dict(),
        "depth": depth_scores.to_dict() if depth_scores.images else None,
    }
    (out / "metrics.json").write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")
    return report


def main(argv: list[str] | None = None) -> int:
    """Run the demo; 2 with one ``error:`` line when something is missing or fails."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    try:
        report = run_demo(args)
    except (ValueError, OSError, RuntimeError, TimeoutError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    status = report["vo_node"]
    print(summary_table(report))
    print(
        f"vo_node: {status['processed']} of {report['frames']} frames processed, "
        f"{status['dropped']} dropped, {status['failed_frames']} failed; "
        f"{float(status['processing_ms_mean']):.1f} ms mean, "
        f"{float(status['processing_ms_p95']):.1f} ms p95 per frame"
    )
    print(f"wrote {args.out}/: trajectory.txt, metrics.json, trajectory.png, depth_*.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
