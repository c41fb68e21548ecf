"""``vo_node``: the SGANVO stereo visual odometry node.

Threads: the executor thread runs the subscriptions, decodes and validates each message,
pairs left and right by stamp (:class:`~sganvo_ros.vo.stereo_sync.StereoPairer`) and drops
the pair into a mailbox of the newest ``waiting_pairs`` pairs. A network thread takes the
oldest of them and runs the network on it (:meth:`~sganvo_ros.vo.odometer.Odometer.begin`),
and a worker thread aligns it (:meth:`~sganvo_ros.vo.odometer.Odometer.finish`) and
publishes, so the network of one pair runs while the pair before it is aligned, and the
pair's stereo matching runs in a thread beside its network (``pipelined_network``; off, the
worker does both, one pair at a time, on one thread). Either way the
trajectory is that of :meth:`~sganvo_ros.vo.odometer.Odometer.step` frame by frame. A frame
that takes longer than the camera's period delays the next one rather than losing it; when
frames keep arriving faster than the odometer runs, the oldest waiting pair is pushed out
(counted as ``dropped_busy``), and the output lags the camera by at most ``waiting_pairs``
frames and the two in the threads. A bad message is counted under its
reason, warned about at most once per ``warn_period`` per reason, and never raises out of
a callback; a frame whose estimate is not finite is counted as failed and publishes nothing.
A frame that lost tracking publishes only its odometry: the held pose with a covariance of
``LOST_VARIANCE`` (a filter such as robot_localization then gives it no weight). The
covariances are the odometer's (:mod:`~sganvo_ros.vo.covariance`), moved onto the base:
the pose's in ``odom``, the twist's in the child frame (REP-105), the step's divided by dt^2.
SIGINT and SIGTERM both stop the node cleanly, writing ``trajectory_file``.

Outputs (relative names): ``odom``, ``path``, ``depth/image``, ``depth/camera_info``;
health on ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``, levels in
:mod:`~sganvo_ros.ros.node_status`), service ``~/reset``
(``std_srvs/Trigger``), TF ``odom -> base_link`` with ``publish_tf`` (the camera mount:
:mod:`~sganvo_ros.ros.transforms`). Every data output carries the stamp of the left image
it came from. The tunables (``live`` in :class:`NodeSettings`) can be set at run time.
"""

from __future__ import annotations

import os
import queue
import re
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import rclpy
import torch
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from sganvo_ros.checkpoint import CheckpointError, resolve_checkpoint
from sganvo_ros.pose_file import write_poses
from sganvo_ros.ros.conversion import (
    MessageError,
    array_to_image,
    camera_info_baseline,
    camera_info_intrinsics,
    camera_to_base,
    image_to_rgb,
    intrinsics_to_camera_info,
    ns_to_stamp,
    odometry_msg,
    pose_stamped_msg,
    stamp_to_ns,
    twist_from_motion,
)
from sganvo_ros.ros.dds_transport import large_image_advice
from sganvo_ros.ros.node_parameters import check_change, declare_settings, settings_with
from sganvo_ros.ros.node_status import NodeStatus, diagnostic_status
from sganvo_ros.ros.transforms import RobotTransforms, Tf2, load_tf2
from sganvo_ros.stop_signals import StopSignals
from sganvo_ros.vo.covariance import conjugate_covariance
from sganvo_ros.vo.network_pass import NetworkPass
from sganvo_ros.vo.odometer import (
    LOST_VARIANCE,
    FrameFailure,
    Odometer,
    OdometerInputError,
    OdometryEstimate,
)
from sganvo_ros.vo.stereo_sync import LatestMailbox, StereoPairer

SIGNAL_POLL_S = 0.1  # the spin loop looks for a shutdown signal this often


@dataclass
class _Frame:
    """A validated stereo pair with its calibration, ready for the worker."""

    stamp_ns: int
    left: np.ndarray
    right: np.ndarray
    intrinsics: np.ndarray
    baseline: float
    frame_id: str
    sequence: int  # stereo pairs formed before this one (minus the origin: its frame index)


class VoNode(Node):
    """Stereo images in; odometry, path, depth and status out."""

    def __init__(
        self, tf2_loader: Callable[[], Tf2 | None] = load_tf2, **node_kwargs: Any
    ) -> None:
        """``tf2_loader`` gives tf2_ros's pieces (tests inject stand-ins); the rest go to Node."""
        super().__init__("vo_node", **node_kwargs)
        self.settings = declare_settings(self)
        s = self.settings
        # Torch's worker threads spin between operations; on a small machine they starve the
        # executor and DDS threads and the network itself stalls (on 2 cores, 2 threads ran the
        # lite model slower than 1), so by default one core is left to ROS. OpenCV's stereo
        # matching gets the same number: by default it takes every core.
        threads = s.torch_threads or max(1, (os.cpu_count() or 1) - 1)
        torch.set_num_threads(threads)
        cv2.setNumThreads(threads)
        checkpoint = resolve_checkpoint(s.checkpoint)
        self.odometer = Odometer.from_checkpoint(checkpoint, s.device, s.odometer_config())
        self._status = NodeStatus(s.warn_period)
        self._lock = threading.Lock()  # calibration and pairing state
        self._odometer_lock = threading.Lock()  # odometer, path and trajectory
        self._pairer: StereoPairer[tuple[np.ndarray, str]] = StereoPairer(
            int(round(s.pairing_tolerance * 1e9))
        )
        self._mailbox: LatestMailbox[_Frame] = LatestMailbox(s.waiting_pairs)
        self._left_calibration: tuple[np.ndarray, int, int] | None = None
        self._right_baseline: float | None = None
        self._waiting: _Frame | None = None  # newest pair that waits for a CameraInfo
        self._sequence = 0  # stereo pairs formed, ever
        self._transport_checked = False  # the first image is checked for big-image advice
        self._origin = 0  # the pair that is frame 0 of the current trajectory
        self._path: deque = deque(maxlen=s.path_max_length or None)
        self._trajectory: list[tuple[int, np.ndarray]] = []
        self._last_log = time.monotonic()

        self._transforms = RobotTransforms(self, s, tf2_loader())
        self._create_interfaces()
        self.add_on_set_parameters_callback(lambda changes: check_change(self.settings, changes))
        self.add_post_set_parameters_callback(self._apply_parameters)
        # pairs the network thread has begun, for the worker: one, so the network runs at
        # most one pair ahead and a slow alignment backs up into the counted mailbox
        self._begun: queue.Queue[tuple[_Frame, NetworkPass]] = queue.Queue(maxsize=1)
        self._threads = [threading.Thread(target=self._work, name="vo_worker", daemon=True)]
        self._pipelined = s.pipelined_network
        if self._pipelined:
            self._threads.append(
                threading.Thread(target=self._run_network, name="vo_network", daemon=True)
            )
        for thread in self._threads:
            thread.start()
        height, width = self.odometer.network_height, self.odometer.network_width
        self.get_logger().info(
            f"loaded {checkpoint} ({width}x{height}, reset every "
            f"{self.odometer.reset_every or 'never'}) on {s.device}; "
            f"left {self.resolve_topic_name(s.left_image_topic)}, "
            f"right {self.resolve_topic_name(s.right_image_topic)}"
        )
        if self.odometer.network.emulated:
            self.get_logger().warning(
                f"network_precision bfloat16: {s.device} has no bfloat16 arithmetic of its "
                "own, so the network runs slower than in float32"
            )

    def _create_interfaces(self) -> None:
        s = self.settings
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=s.qos_depth,
            reliability=ReliabilityPolicy.BEST_EFFORT
            if s.qos_reliability == "best_effort"
            else ReliabilityPolicy.RELIABLE,
        )
        self.create_subscription(Image, s.left_image_topic, self._on_left, qos)
        self.create_subscription(Image, s.right_image_topic, self._on_right, qos)
        self.create_subscription(CameraInfo, s.left_camera_info_topic, self._on_left_info, qos)
        self.create_subscription(CameraInfo, s.right_camera_info_topic, self._on_right_info, qos)
        self._odom_pub = self.create_publisher(Odometry, "odom", 10)
        self._path_pub = self.create_publisher(PathMsg, "path", 10)
        self._depth_pub = self.create_publisher(Image, "depth/image", 10)
        self._depth_info_pub = self.create_publisher(CameraInfo, "depth/camera_info", 10)
        self._status_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_timer(s.status_period, self._publish_status)

    # ---- parameters ---------------------------------------------------------------------

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        """Hand accepted changes to their users; the worker sees them from its next frame."""
        settings = settings_with(self.settings, parameters)
        with self._odometer_lock:
            if settings.odometer_config() != self.odometer.config:
                self.odometer.reconfigure(settings.odometer_config())
            self._path = deque(self._path, maxlen=settings.path_max_length or None)
            self.settings = settings
        with self._lock:
            self._pairer.tolerance_ns = int(round(settings.pairing_tolerance * 1e9))
        self._status.warn_period_s = settings.warn_period
        changed = ", ".join(f"{p.name}={p.value!r}" for p in parameters)
        self.get_logger().info(f"parameters set at run time: {changed}")

    # ---- subscriptions (executor thread) ----------------------------------------------

    def _on_left(self, msg: Image) -> None:
        self._guarded(self._take_image, msg, "left")

    def _on_right(self, msg: Image) -> None:
        self._guarded(self._take_image, msg, "right")

    def _on_left_info(self, msg: CameraInfo) -> None:
        self._guarded(self._take_info, msg, "left")

    def _on_right_info(self, msg: CameraInfo) -> None:
        self._guarded(self._take_info, msg, "right")

    def _guarded(self, handler, msg, side: str) -> None:
        """Run a callback body; nothing it raises may reach the executor."""
        try:
            handler(msg, side)
        except MessageError as err:
            self._reject(f"bad_{err.reason}", str(err))
        except Exception as err:  # noqa: BLE001 - a callback must never take the node down
            self._reject("internal_errors", f"{type(err).__name__}: {err}")

    def _take_image(self, msg: Image, side: str) -> None:
        topic = (
            self.settings.left_image_topic if side == "left" else self.settings.right_image_topic
        )
        self._status.count(f"received_{side}")
        if not self._transport_checked:
            self._transport_checked = True
            advice = large_image_advice(len(msg.data), self.settings.qos_reliability)
            if advice:
                self.get_logger().warning(advice)
        pixels = image_to_rgb(msg, topic)
        stamp_ns = stamp_to_ns(msg.header.stamp)
        with self._lock:
            add = self._pairer.add_left if side == "left" else self._pairer.add_right
            unpaired_before = self._pairer.unpaired
            pair = add(stamp_ns, (pixels, msg.header.frame_id))
            lost = self._pairer.unpaired - unpaired_before
        if lost:
            self._status.count("dropped_unpaired", lost)
            self._reject(
                "dropped_unpaired",
                f"image without a partner within {self.settings.pairing_tolerance} s dropped "
                f"(are {self.settings.left_image_topic} and {self.settings.right_image_topic} "
                "both published, with matching stamps?)",
                count=False,
            )
        if pair is None:
            return
        (left, frame_id), (right, _) = pair.left, pair.right
        if left.shape != right.shape:
            self._reject(
                "dropped_size_mismatch",
                f"left image {left.shape[1]}x{left.shape[0]} and right image "
                f"{right.shape[1]}x{right.shape[0]} differ in size; pair dropped",
            )
            return
        self._status.pair_formed(frame_id)
        with self._lock:
            self._sequence += 1
            sequence = self._sequence - 1
        frame = _Frame(pair.stamp_ns, left, right, np.zeros((3, 3)), 0.0, frame_id, sequence)
        self._dispatch(frame)

    def _take_info(self, msg: CameraInfo, side: str) -> None:
        s = self.settings
        topic = s.left_camera_info_topic if side == "left" else s.right_camera_info_topic
        self._status.count(f"received_{side}_info")
        if side == "left":
            calibration = (camera_info_intrinsics(msg, topic), int(msg.width), int(msg.height))
            with self._lock:
                self._left_calibration = calibration
        else:
            camera_info_intrinsics(msg, topic)
            baseline = camera_info_baseline(msg, topic)
            with self._lock:
                self._right_baseline = baseline
        with self._lock:
            waiting, self._waiting = self._waiting, None
        if waiting is not None:
            self._dispatch(waiting)

    def _calibration_for(self, frame: _Frame) -> tuple[np.ndarray, float] | None:
        """``(K, baseline)`` for a frame from CameraInfo or the fallback parameters."""
        s = self.settings
        height, width = frame.left.shape[:2]
        with self._lock:
            left, baseline = self._left_calibration, self._right_baseline
        if left is not None:
            k, info_width, info_height = left
            if (info_width, info_height) != (width, height):
                raise MessageError(
                    "calibration",
                    f"{s.left_camera_info_topic}: CameraInfo is {info_width}x{info_height} "
                    f"but the image is {width}x{height}",
                )
        elif s.fallback_k is not None:
            k = s.fallback_k
        else:
            return None
        if baseline is None and s.fallback_baseline > 0:
            baseline = s.fallback_baseline
        return None if baseline is None else (k, baseline)

    def _dispatch(self, frame: _Frame) -> None:
        """Hand a pair to the worker, or park it until its calibration arrives."""
        try:
            calibration = self._calibration_for(frame)
        except MessageError as err:
            self._reject(f"bad_{err.reason}", str(err))
            return
        self._status.waiting_for_camera_info(calibration is None)
        if calibration is None:
            with self._lock:
                replaced = self._waiting is not None
                self._waiting = frame
            if replaced:
                self._reject(
                    "dropped_no_camera_info",
                    f"waiting for CameraInfo on {self.settings.left_camera_info_topic} and "
                    f"{self.settings.right_camera_info_topic} (or set fallback_intrinsics "
                    "and fallback_baseline)",
                )
            return
        frame.intrinsics, frame.baseline = calibration
        if self._mailbox.put(frame):
            self._status.count("dropped_busy")

    # ---- network and worker threads ----------------------------------------------------

    def _run_network(self) -> None:
        """Begin each pair of the mailbox and hand it to the worker (``pipelined_network``)."""
        while not self._mailbox.closed:
            frame = self._mailbox.get(timeout=0.2)
            if frame is None:
                continue
            network_pass = self._kept_alive(self._begin, frame)
            while network_pass is not None and not self._mailbox.closed:
                try:
                    self._begun.put((frame, network_pass), timeout=0.2)
                    break
                except queue.Full:
                    continue
            # what the next pair's network needs of this one, before that pair comes
            self._kept_alive(self.odometer.prepare_next)

    def _begin(self, frame: _Frame) -> NetworkPass | None:
        try:
            return self.odometer.begin(
                frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
            )
        except OdometerInputError as err:
            self._reject("bad_calibration", str(err))
            return None

    def _work(self) -> None:
        while not self._mailbox.closed:
            if self._pipelined:
                try:
                    frame, network_pass = self._begun.get(timeout=0.2)
                except queue.Empty:
                    continue
            else:
                frame, network_pass = self._mailbox.get(timeout=0.2), None
                if frame is None:
                    continue
            self._kept_alive(self._process, frame, network_pass)

    def _kept_alive(self, work: Callable, *args: Any) -> Any:
        """Run ``work``; an exception is counted (``internal_errors``), never kills the thread."""
        try:
            return work(*args)
        except Exception as err:  # noqa: BLE001 - keep the thread alive
            if self.context.ok():  # else shutting down: publishers are gone
                self._reject("internal_errors", f"{type(err).__name__}: {err}")
            return None

    def _process(self, frame: _Frame, network_pass: NetworkPass | None) -> None:
        """Align (and, unless the network thread did, begin) one pair, and publish it."""
        start = time.perf_counter()
        network_seconds = 0.0 if network_pass is None else network_pass.seconds
        with self._odometer_lock:
            with self._lock:
                before_reset = frame.sequence < self._origin
            if before_reset:
                self._status.count("dropped_reset")
                return  # formed before a reset: it belongs to no trajectory
            last = self.odometer.last_stamp_ns
            if last is not None and frame.stamp_ns == last:
                self._reject("dropped_duplicate_stamp", f"second frame at stamp {last} ns")
                return
            if last is not None and frame.stamp_ns < last:
                self.get_logger().warning(
                    f"stamp went back from {last} to {frame.stamp_ns} ns (bag loop?): "
                    "resetting odometry"
                )
                self._reset_odometry("resets_stamp_backwards", origin=frame.sequence)
            if network_pass is None:
                network_pass = self._begin(frame)
                if network_pass is None:
                    return
            try:
                estimate = self.odometer.finish(network_pass)
            except OdometerInputError as err:
                self._reject("bad_calibration", str(err))
                return
            except FrameFailure as err:
                self._reject("failed_frames", str(err))
                return
            self._publish(frame, estimate)
        # The frame first: a status published in between never counts a loss it cannot show.
        self._status.processed(network_seconds + time.perf_counter() - start, estimate)
        if not self._pipelined:  # else the network thread runs it
            self._kept_alive(self.odometer.prepare_next)
        if estimate.tracking_lost:
            self._reject(
                "lost_frames",
                f"tracking lost at {frame.stamp_ns} ns: {estimate.lost_reason}; pose held",
            )

    def _publish(self, frame: _Frame, estimate: OdometryEstimate) -> None:
        s = self.settings
        stamp = ns_to_stamp(frame.stamp_ns)
        camera_frame = s.camera_frame or frame.frame_id or "camera_optical_frame"
        odom_header = Header(stamp=stamp, frame_id=s.odom_frame)
        t_base_cam = self._transforms.base_to_camera(camera_frame, stamp)
        t_odom_base = camera_to_base(estimate.t_odom_cam, t_base_cam)
        step_base = camera_to_base(estimate.t_prev_cur, t_base_cam)
        linear, angular = twist_from_motion(step_base, estimate.dt_s)
        pose_covariance = conjugate_covariance(
            estimate.pose_covariance, estimate.t_odom_cam, t_base_cam
        )
        twist_covariance = conjugate_covariance(
            estimate.step_covariance, estimate.t_prev_cur, t_base_cam
        ) / ((estimate.dt_s or 1.0) ** 2)
        if estimate.tracking_lost:  # the held pose and zero twist, marked unknown
            pose_covariance = twist_covariance = LOST_VARIANCE * np.eye(6)
        self._odom_pub.publish(
            odometry_msg(
                odom_header,
                s.base_frame,
                t_odom_base,
                pose_covariance,
                linear,
                angular,
                twist_covariance,
            )
        )
        if estimate.tracking_lost:
            return  # no path, trajectory, depth or TF from a frame no motion explains
        self._path.append(pose_stamped_msg(odom_header, t_odom_base))
        self._path_pub.publish(PathMsg(header=odom_header, poses=list(self._path)))
        self._trajectory.append((frame.sequence - self._origin, estimate.t_odom_cam))
        if s.publish_depth and estimate.index % s.depth_every == 0:
            depth_header = Header(stamp=stamp, frame_id=camera_frame)
            self._depth_pub.publish(array_to_image(estimate.depth, "32FC1", depth_header))
            height, width = estimate.depth.shape
            self._depth_info_pub.publish(
                intrinsics_to_camera_info(estimate.intrinsics, width, height, depth_header)
            )
        self._transforms.publish_odometry(stamp, t_odom_base)

    def _reset_odometry(self, counter: str, origin: int | None = None) -> None:
        """Start a new trajectory at pair ``origin``, default the next one (odometer lock held)."""
        self.odometer.reset()
        self._path.clear()
        self._trajectory.clear()
        self._status.count(counter)
        with self._lock:
            self._origin = self._sequence if origin is None else origin

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        # A pair still waiting (mailbox or CameraInfo) is dropped by _process as dropped_reset.
        with self._odometer_lock:
            self._reset_odometry("resets_service")
        self.get_logger().info("odometry reset by service call")
        response.success = True
        response.message = "odometry reset: state, pose and path cleared"
        return response

    # ---- status ---------------------------------------------------------------------------

    def _reject(self, counter: str, text: str, count: bool = True) -> None:
        """Count a dropped or bad message and warn, at most once per warn_period per kind."""
        warning = self._status.reject(counter, text, count)
        if warning is not None:
            self.get_logger().warning(warning)

    def status(self) -> dict[str, float]:
        """Return the key-values ``/diagnostics`` publishes (:meth:`NodeStatus.values`)."""
        return self._status.values()

    def _publish_status(self) -> None:
        """Publish the health on ``/diagnostics``, named after the node, for its camera.

        ``hardware_id`` is the left camera's optical frame (``camera_frame``, else the left
        image's frame_id; the left image topic until the first pair), as camera drivers name
        their device, so two cameras' odometry nodes tell apart in rqt_robot_monitor.
        """
        s = self.settings
        values = self.status()
        name = f"{self.get_fully_qualified_name().lstrip('/')}: visual odometry"
        hardware_id = (
            s.camera_frame
            or self._status.camera_frame
            or self.resolve_topic_name(s.left_image_topic)
        )
        problems = self._status.problems(s, self.resolve_topic_name)
        status = diagnostic_status(values, problems, name, hardware_id)
        self._status_pub.publish(
            DiagnosticArray(header=Header(stamp=self.get_clock().now().to_msg()), status=[status])
        )
        now = time.monotonic()
        if now - self._last_log >= self.settings.log_period:
            self._last_log = now
            self.get_logger().info(
                f"processed {values['processed']}, received pairs {values['pairs']}, dropped "
                f"{values['dropped']}; processing mean {values['processing_ms_mean']:.1f} ms, "
                f"p95 {values['processing_ms_p95']:.1f} ms"
            )

    # ---- shutdown -------------------------------------------------------------------------

    def write_trajectory(self) -> Path | None:
        """Write the camera trajectory in KITTI form (indexed when frames are missing)."""
        if not self.settings.trajectory_file:
            return None
        with self._odometer_lock:
            trajectory = list(self._trajectory)
        path = Path(self.settings.trajectory_file).expanduser()
        if not trajectory:
            self.get_logger().warning(f"no frames processed; {path} not written")
            return None
        frames = np.array([index for index, _ in trajectory])
        poses = np.stack([pose for _, pose in trajectory])
        contiguous = np.array_equal(frames, np.arange(len(frames)))
        write_poses(path, poses, None if contiguous else frames)
        self.get_logger().info(f"wrote {len(poses)} poses to {path}")
        return path

    def close(self) -> None:
        """Stop the worker and write the trajectory; call before destroy_node."""
        self._mailbox.close()
        for thread in self._threads:
            thread.join(timeout=10.0)
        self.write_trajectory()


def _announce_shutdown(received: signal.Signals) -> None:
    rclpy.logging.get_logger("vo_node").info(
        f"{received.name} received: shutting down (send it again to stop at once)"
    )


def _spin_until_signal(
    executor: SingleThreadedExecutor, context: rclpy.Context, signals: StopSignals
) -> None:
    """Spin in SIGNAL_POLL_S slices: a Python signal handler runs only once the wait returns.

    The node runs in its own Context, for which rclpy installs no handler: without
    :class:`StopSignals` SIGTERM would kill it before the trajectory is written.
    """
    while not signals.requested and context.ok():
        try:
            executor.spin_once(timeout_sec=SIGNAL_POLL_S)
        except ExternalShutdownException:
            return


def _start_up_error(text: str) -> int:
    """Print the one ``error:`` line of a start-up failure; the exit status 2."""
    print(f"error: {text}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    """Run ``vo_node`` until SIGINT or SIGTERM; 2, with one ``error:`` line, at a bad start."""
    args = sys.argv if argv is None else ["vo_node", *argv]
    context = rclpy.Context()
    try:
        rclpy.init(args=args, context=context)
    except RuntimeError as err:  # rclpy's RCLError: ROS arguments it cannot parse
        return _start_up_error(re.sub(r", at \S+:\d+", "", str(err)))
    node = None
    with StopSignals(_announce_shutdown) as signals:
        try:
            try:
                node = VoNode(context=context)
            except (FileNotFoundError, CheckpointError, ValueError) as err:
                return _start_up_error(str(err))
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            _spin_until_signal(executor, context, signals)
            return 0
        finally:
            if node is not None:
                node.close()
                node.destroy_node()
            rclpy.try_shutdown(context=context)


if __name__ == "__main__":
    sys.exit(main())
