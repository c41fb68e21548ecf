"""vo_node's TF through stand-in tf2_ros pieces: what it sends, and where the mount comes from.

No tf2_ros wheel exists for this machine, so the node gets recording broadcasters and a
buffer that knows what each test says TF knows.
"""

import numpy as np
import pytest
from std_msgs.msg import Header
from vo_testkit import (
    INTRINSICS,
    PERIOD_NS,
    START_NS,
    isolate_ros,
    send_and_wait,
    texture_frames,
    tiny_model,
    wait_until,
)

from sganvo_ros.ros.conversion import (
    camera_to_base,
    extrinsic_matrix,
    pose_to_matrix,
    stamp_to_ns,
    transform_msg,
    transform_to_matrix,
)
from sganvo_ros.ros.transforms import Tf2
from sganvo_ros.vo.odometer import Odometer, OdometerConfig

pytestmark = pytest.mark.ros
isolate_ros()
FRAMES = texture_frames(3)
STAMPS = [START_NS + i * PERIOD_NS for i in range(len(FRAMES))]
CAMERA = "camera_color_left"  # the frame_id of the driver's left images
PARAMETER_MOUNT = extrinsic_matrix([0.0, 0.0, 0.0], [-0.5, 0.5, -0.5, 0.5])  # the defaults
URDF_MOUNT = extrinsic_matrix([0.3, -0.1, 1.2], [-0.56, 0.43, -0.45, 0.55])  # pitched, offset


class LookupFailed(Exception):
    """The stand-in of tf2's TransformException."""


class StandInTf2:
    """Recording broadcasters and a buffer that knows ``known`` ``{(parent, child): T}``."""

    def __init__(self, known: dict[tuple[str, str], np.ndarray]) -> None:
        self.known = known
        self.sent: list = []
        self.static_sent: list = []
        self.lookups: list[tuple[str, str, float]] = []
        self.listeners = 0

    def tf2(self) -> Tf2:
        return Tf2(
            broadcaster=lambda node: _Broadcaster(self.sent),
            static_broadcaster=lambda node: _Broadcaster(self.static_sent),
            listener=self._listener,
            lookup_error=LookupFailed,
        )

    def _listener(self, node):
        self.listeners += 1
        return self  # a TransformListener: lookups go through its .buffer

    @property
    def buffer(self):
        return self

    def lookup_transform(self, target, source, time, timeout):
        self.lookups.append((target, source, timeout.nanoseconds / 1e9))
        if (target, source) not in self.known:
            raise LookupFailed(f'"{target}" passed to lookupTransform does not exist')
        return transform_msg(Header(frame_id=target), source, self.known[(target, source)])


class _Broadcaster:
    def __init__(self, sent: list) -> None:
        self._sent = sent

    def sendTransform(self, transform) -> None:  # noqa: N802 - tf2_ros's name
        self._sent.append(transform)


def run(node_rig, tf2: StandInTf2 | None, **overrides):
    """Feed FRAMES to a node on ``tf2``; return its odometry messages."""
    loader = (lambda: None) if tf2 is None else tf2.tf2
    _, driver, recorder = node_rig.start({"tf2_loader": loader}, **overrides)
    send_and_wait(driver, recorder, FRAMES)
    if tf2 is not None and overrides.get("publish_tf", True):
        # the worker sends a frame's TF just after its odometry message
        wait_until(lambda: len(tf2.sent) == len(FRAMES), 10, "the odom -> base transforms")
    return recorder.get("odom")


def offline_base_poses(mount: np.ndarray) -> np.ndarray:
    odometer = Odometer(tiny_model(), OdometerConfig())
    poses = [
        odometer.step(left, right, INTRINSICS, stamp, 0.54).t_odom_cam
        for (left, right), stamp in zip(FRAMES, STAMPS, strict=True)
    ]
    return np.stack([camera_to_base(pose, mount) for pose in poses])


def matrices(transforms) -> np.ndarray:
    return np.stack([transform_to_matrix(t.transform) for t in transforms])


def test_the_two_mounts_give_different_base_poses():
    """Else the tests below could not tell which mount the node used."""
    assert not np.allclose(offline_base_poses(URDF_MOUNT), offline_base_poses(PARAMETER_MOUNT))


def test_odom_to_base_is_broadcast_at_each_left_stamp_with_the_mount_found_in_tf(node_rig, capfd):
    tf = StandInTf2({("base_link", CAMERA): URDF_MOUNT})
    odometry = run(node_rig, tf, camera_tf_timeout=0.5)
    assert tf.lookups == [("base_link", CAMERA, 0.5)]  # looked up once, at the first frame
    assert [(t.header.frame_id, t.child_frame_id) for t in tf.sent] == [("odom", "base_link")] * 3
    assert [stamp_to_ns(t.header.stamp) for t in tf.sent] == STAMPS
    expected = offline_base_poses(URDF_MOUNT)
    np.testing.assert_allclose(matrices(tf.sent), expected, atol=1e-9)
    poses = np.stack([pose_to_matrix(m.pose.pose) for m in odometry])
    np.testing.assert_allclose(poses, expected, atol=1e-9)
    assert tf.static_sent == []  # the URDF's camera keeps its one parent
    assert f"base_link -> {CAMERA} from TF" in capfd.readouterr().err


def test_without_the_mount_in_tf_the_parameters_are_used_and_said_so(node_rig, capfd):
    tf = StandInTf2({})
    odometry = run(node_rig, tf, camera_tf_timeout=0.0)
    poses = np.stack([pose_to_matrix(m.pose.pose) for m in odometry])
    np.testing.assert_allclose(poses, offline_base_poses(PARAMETER_MOUNT), atol=1e-9)
    assert len(tf.lookups) == 1 and tf.static_sent == []
    warnings = [line for line in capfd.readouterr().err.splitlines() if "no TF" in line]
    assert len(warnings) == 1, warnings
    assert f"no TF base_link -> {CAMERA} within camera_tf_timeout 0 s" in warnings[0]
    assert "using the base_to_camera_* parameters" in warnings[0]


def test_publish_camera_tf_broadcasts_the_parameters_mount_once_and_looks_nothing_up(node_rig):
    tf = StandInTf2({("base_link", CAMERA): URDF_MOUNT})
    translation, rotation = [0.3, -0.1, 1.2], [-0.56, 0.43, -0.45, 0.55]
    odometry = run(
        node_rig,
        tf,
        publish_camera_tf=True,
        base_to_camera_translation=translation,
        base_to_camera_rotation=rotation,
    )
    assert tf.listeners == 0 and tf.lookups == []
    [static] = tf.static_sent
    assert (static.header.frame_id, static.child_frame_id) == ("base_link", CAMERA)
    assert stamp_to_ns(static.header.stamp) == STAMPS[0]
    np.testing.assert_allclose(transform_to_matrix(static.transform), URDF_MOUNT, atol=1e-12)
    assert len(tf.sent) == 3  # odom -> base goes on as well
    poses = np.stack([pose_to_matrix(m.pose.pose) for m in odometry])
    np.testing.assert_allclose(poses, offline_base_poses(URDF_MOUNT), atol=1e-9)


def test_publish_tf_off_sends_nothing_but_still_finds_the_mount_in_tf(node_rig):
    tf = StandInTf2({("base_link", CAMERA): URDF_MOUNT})
    odometry = run(node_rig, tf, publish_tf=False)
    assert tf.sent == [] and tf.static_sent == []
    poses = np.stack([pose_to_matrix(m.pose.pose) for m in odometry])
    np.testing.assert_allclose(poses, offline_base_poses(URDF_MOUNT), atol=1e-9)


def test_without_tf2_ros_the_node_runs_on_the_parameters_and_warns_once(node_rig, capfd):
    odometry = run(node_rig, None)
    poses = np.stack([pose_to_matrix(m.pose.pose) for m in odometry])
    np.testing.assert_allclose(poses, offline_base_poses(PARAMETER_MOUNT), atol=1e-9)
    err = capfd.readouterr().err
    assert err.count("tf2_ros cannot be imported: no TF is broadcast") == 1
    assert f"base_link -> {CAMERA} from the base_to_camera_* parameters (no tf2_ros)" in err
