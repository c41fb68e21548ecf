import math

import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from sganvo_ros.ros.conversion import (
    FORWARD_OPTICAL_ROTATION,
    MessageError,
    array_to_image,
    camera_info_baseline,
    camera_info_intrinsics,
    camera_to_base,
    extrinsic_matrix,
    image_to_array,
    image_to_rgb,
    intrinsics_to_camera_info,
    matrix_to_pose,
    ns_to_stamp,
    odometry_msg,
    pose_to_matrix,
    stamp_to_ns,
    transform_msg,
    transform_to_matrix,
    twist_from_motion,
)

RNG = np.random.default_rng(3)
HEADER = Header(frame_id="camera_color_left")


def _image(encoding, height=4, width=5, step=None, data=None, bigendian=0):
    msg = Image(header=HEADER, height=height, width=width, encoding=encoding)
    msg.is_bigendian = bigendian
    channels = {"rgb8": 3, "bgr8": 3, "mono8": 1, "rgba8": 4, "bgra8": 4, "32FC1": 4}.get(
        encoding, 3
    )
    msg.step = width * channels if step is None else step
    msg.data = bytes(msg.step * height) if data is None else data
    return msg


@pytest.mark.parametrize(
    ("encoding", "shape", "dtype"),
    [
        ("rgb8", (4, 5, 3), np.uint8),
        ("bgr8", (4, 5, 3), np.uint8),
        ("mono8", (4, 5), np.uint8),
        ("rgba8", (4, 5, 4), np.uint8),
        ("bgra8", (4, 5, 4), np.uint8),
        ("32FC1", (4, 5), np.float32),
    ],
)
def test_every_encoding_round_trips(encoding, shape, dtype):
    if dtype == np.uint8:
        pixels = RNG.integers(0, 256, shape, dtype=np.uint8)
    else:
        pixels = RNG.uniform(0.5, 80.0, shape).astype(np.float32)
    msg = array_to_image(pixels, encoding, HEADER)
    assert (msg.height, msg.width, msg.encoding, msg.header.frame_id) == (
        4,
        5,
        encoding,
        "camera_color_left",
    )
    np.testing.assert_array_equal(image_to_array(msg), pixels)


def test_colour_encodings_become_rgb():
    rgb = RNG.integers(0, 256, (3, 4, 3), dtype=np.uint8)
    np.testing.assert_array_equal(image_to_rgb(array_to_image(rgb, "rgb8", HEADER)), rgb)
    bgr = np.ascontiguousarray(rgb[:, :, ::-1])
    np.testing.assert_array_equal(image_to_rgb(array_to_image(bgr, "bgr8", HEADER)), rgb)
    alpha = np.full((3, 4, 1), 7, np.uint8)
    rgba = np.concatenate([rgb, alpha], axis=2)
    np.testing.assert_array_equal(image_to_rgb(array_to_image(rgba, "rgba8", HEADER)), rgb)
    bgra = np.concatenate([bgr, alpha], axis=2)
    np.testing.assert_array_equal(image_to_rgb(array_to_image(bgra, "bgra8", HEADER)), rgb)
    grey = rgb[:, :, 0].copy()
    np.testing.assert_array_equal(
        image_to_rgb(array_to_image(grey, "mono8", HEADER)), np.stack([grey] * 3, axis=2)
    )


def test_row_padding_and_big_endian_floats_are_honoured():
    rgb = RNG.integers(0, 256, (2, 3, 3), dtype=np.uint8)
    padded = np.zeros((2, 12), np.uint8)
    padded[:, :9] = rgb.reshape(2, 9)
    msg = _image("rgb8", height=2, width=3, step=12, data=padded.tobytes())
    np.testing.assert_array_equal(image_to_rgb(msg), rgb)

    depth = np.array([[1.5, 2.0], [3.25, 40.0]], dtype=">f4")
    msg = _image("32FC1", height=2, width=2, data=depth.tobytes(), bigendian=1)
    np.testing.assert_array_equal(image_to_array(msg), depth.astype(np.float32))


@pytest.mark.parametrize(
    ("msg", "reason", "words"),
    [
        (_image("yuv422"), "encoding", "unsupported encoding 'yuv422'"),
        (_image("16UC1"), "encoding", "unsupported encoding"),
        (_image("rgb8", height=0), "size", "zero-size image 5x0"),
        (_image("rgb8", width=0, step=0), "size", "zero-size"),
        (_image("rgb8", data=b""), "buffer", "needs 60 bytes, got 0"),
        (_image("rgb8", data=bytes(59)), "buffer", "needs 60 bytes, got 59"),
        (_image("rgb8", step=14), "buffer", "step 14 is shorter than a 5-pixel rgb8 row"),
    ],
)
def test_malformed_images_raise_a_named_reason(msg, reason, words):
    with pytest.raises(MessageError, match=words) as info:
        image_to_rgb(msg, "/left")
    assert info.value.reason == reason
    assert str(info.value).startswith("/left: ")


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_float_images_are_rejected(bad):
    depth = np.ones((2, 2), np.float32)
    depth[1, 0] = bad
    with pytest.raises(MessageError) as info:
        image_to_array(array_to_image(depth, "32FC1", HEADER), "/depth")
    assert info.value.reason == "nonfinite"


def test_a_float_image_is_not_a_camera_image():
    msg = array_to_image(np.ones((2, 2), np.float32), "32FC1", HEADER)
    with pytest.raises(MessageError, match="not a camera image") as info:
        image_to_rgb(msg, "/left")
    assert info.value.reason == "encoding"


def test_array_to_image_refuses_wrong_shapes():
    with pytest.raises(MessageError, match="3 channel"):
        array_to_image(np.zeros((2, 2), np.uint8), "rgb8", HEADER)
    with pytest.raises(MessageError, match="cannot write"):
        array_to_image(np.zeros((2, 2), np.uint8), "nv12", HEADER)


def _camera_info(fx=700.0, tx=0.0, width=1241, height=376, **k_entries):
    """Build a CameraInfo; ``k_entries`` (``k0`` .. ``k8``) override entries of ``K``."""
    info = CameraInfo(width=width, height=height)
    k = [fx, 0.0, 600.0, 0.0, fx, 180.0, 0.0, 0.0, 1.0]
    for key, value in k_entries.items():
        k[int(key[1:])] = value
    info.k = k
    info.p = [fx, 0.0, 600.0, tx, 0.0, fx, 180.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    return info


def test_camera_info_gives_k_and_baseline():
    np.testing.assert_allclose(
        camera_info_intrinsics(_camera_info()),
        [[700.0, 0.0, 600.0], [0.0, 700.0, 180.0], [0.0, 0.0, 1.0]],
    )
    assert camera_info_baseline(_camera_info(tx=-700.0 * 0.54)) == pytest.approx(0.54)


@pytest.mark.parametrize(
    ("info", "words"),
    [
        (_camera_info(fx=0.0), "invalid K"),
        (_camera_info(fx=math.nan), "invalid K"),
        (_camera_info(width=0), "zero image size"),
        # finite in float64, but inf or 0 in the network's float32
        (_camera_info(fx=1e300), "invalid K"),
        (_camera_info(k4=1e-300), "invalid K"),
        (_camera_info(k1=1e300), "invalid K"),
        (_camera_info(k6=1e300), "invalid K"),
        (_camera_info(k8=2.0), "invalid K"),
        (_camera_info(k2=1241.5), "principal point"),
        (_camera_info(k5=-1.0), "principal point"),
        (_camera_info(k5=math.nan), "principal point"),
    ],
)
def test_bad_camera_info_is_rejected(info, words):
    with pytest.raises(MessageError, match=words) as error:
        camera_info_intrinsics(info, "/info")
    assert error.value.reason == "calibration"
    assert str(error.value).startswith("/info: ")


def test_a_principal_point_on_the_image_border_is_accepted():
    assert camera_info_intrinsics(_camera_info(k2=1241.0, k5=0.0))[0, 2] == 1241.0


@pytest.mark.parametrize(
    ("info", "words"),
    [
        (_camera_info(tx=0.0), "no right-camera baseline"),
        (_camera_info(tx=700.0 * 0.54), "no right-camera baseline"),
        (_camera_info(tx=math.nan), "no right-camera baseline"),
        (_camera_info(tx=-1e300), "baseline of 1.42857e\\+297 m"),
        (_camera_info(tx=-1e-300), "baseline of 1.42857e-303 m"),
        (_camera_info(tx=-math.inf), "baseline of inf m"),
        (_camera_info(fx=1e300, tx=-1e300 * 0.54), "P\\[0,0\\]=1e\\+300 is no focal length"),
    ],
)
def test_a_right_camera_info_without_a_plausible_baseline_is_rejected(info, words):
    with pytest.raises(MessageError, match=words) as error:
        camera_info_baseline(info, "/right/info")
    assert error.value.reason == "calibration"
    assert str(error.value).startswith("/right/info: P[0,")


def test_network_camera_info_carries_k_in_k_and_p():
    k = np.array([[50.0, 0.0, 48.0], [0.0, 51.0, 16.0], [0.0, 0.0, 1.0]])
    info = intrinsics_to_camera_info(k, 96, 32, HEADER)
    assert (info.width, info.height, info.header.frame_id) == (96, 32, "camera_color_left")
    np.testing.assert_allclose(camera_info_intrinsics(info), k)
    np.testing.assert_allclose(np.asarray(info.p).reshape(3, 4)[:, :3], k)


def test_stamps_convert_exactly():
    stamp_ns = 1_700_000_123_456_789_012
    stamp = ns_to_stamp(stamp_ns)
    assert (stamp.sec, stamp.nanosec) == (1_700_000_123, 456_789_012)
    assert stamp_to_ns(stamp) == stamp_ns


def test_default_extrinsic_looks_forward():
    t_base_cam = extrinsic_matrix([0.0, 0.0, 0.0], [-0.5, 0.5, -0.5, 0.5])
    np.testing.assert_allclose(t_base_cam[:3, :3], FORWARD_OPTICAL_ROTATION, atol=1e-12)
    # one metre along the optical axis is one metre forward (base x) ...
    t_cam = np.eye(4)
    t_cam[2, 3] = 1.0
    t_base = camera_to_base(t_cam, t_base_cam)
    np.testing.assert_allclose(t_base[:3, 3], [1.0, 0.0, 0.0], atol=1e-12)
    # ... and a rotation about the optical y axis (down) is a pure yaw of the base
    yaw = np.eye(4)
    c, s = math.cos(0.1), math.sin(0.1)
    yaw[:3, :3] = [[c, 0, -s], [0, 1, 0], [s, 0, c]]
    base_rotation = camera_to_base(yaw, t_base_cam)[:3, :3]
    np.testing.assert_allclose(base_rotation[2], [0.0, 0.0, 1.0], atol=1e-12)


def test_extrinsic_rejects_bad_values():
    with pytest.raises(ValueError, match="translation"):
        extrinsic_matrix([0.0, 0.0], [0.0, 0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="quaternion"):
        extrinsic_matrix([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0])


def test_pose_messages_round_trip_and_odometry_fields():
    transform = np.eye(4)
    angle = 0.7
    transform[:3, :3] = [
        [math.cos(angle), -math.sin(angle), 0.0],
        [math.sin(angle), math.cos(angle), 0.0],
        [0.0, 0.0, 1.0],
    ]
    transform[:3, 3] = [1.0, -2.0, 0.5]
    np.testing.assert_allclose(pose_to_matrix(matrix_to_pose(transform)), transform, atol=1e-12)
    covariance = np.diag(np.arange(1.0, 7.0))
    msg = odometry_msg(
        Header(frame_id="odom", stamp=ns_to_stamp(5)),
        "base_link",
        transform,
        covariance,
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 0.0, 0.2]),
        2 * covariance,
    )
    assert (msg.header.frame_id, msg.child_frame_id, msg.header.stamp.nanosec) == (
        "odom",
        "base_link",
        5,
    )
    np.testing.assert_allclose(np.asarray(msg.pose.covariance).reshape(6, 6), covariance)
    np.testing.assert_allclose(np.asarray(msg.twist.covariance).reshape(6, 6), 2 * covariance)
    assert msg.twist.twist.angular.z == pytest.approx(0.2)
    tf = transform_msg(Header(frame_id="odom"), "base_link", transform)
    assert tf.child_frame_id == "base_link" and tf.transform.translation.y == -2.0
    np.testing.assert_allclose(transform_to_matrix(tf.transform), transform, atol=1e-12)


def test_twist_from_motion_divides_by_dt():
    motion = np.eye(4)
    motion[:3, :3] = [
        [math.cos(0.1), -math.sin(0.1), 0],
        [math.sin(0.1), math.cos(0.1), 0],
        [0, 0, 1],
    ]
    motion[:3, 3] = [0.8, 0.0, 0.0]
    linear, angular = twist_from_motion(motion, 0.1)
    np.testing.assert_allclose(linear, [8.0, 0.0, 0.0])
    np.testing.assert_allclose(angular, [0.0, 0.0, 1.0], atol=1e-12)
    assert np.all(twist_from_motion(motion, None)[0] == 0)
