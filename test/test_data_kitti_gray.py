"""KITTI odometry's grayscale set: folder -> mono8 bag -> frames -> odometer, and the choice."""

import logging

import numpy as np
import pytest
from kitti_testkit import GRAY_FOCAL_SCALE, gray_sequence
from rosbags.rosbag2 import Reader
from vo_testkit import IMAGE_HEIGHT, IMAGE_WIDTH, make_checkpoint, tiny_model

from sganvo_ros.data import DataError, KittiSequence, open_stereo_source
from sganvo_ros.data import ros_messages as msgs
from sganvo_ros.data.camera_pair import GRAY
from sganvo_ros.data.kitti import read_calibration, read_rgb
from sganvo_ros.data.kitti2bag import main as kitti2bag
from sganvo_ros.evaluate.cli import main as sganvo_eval
from sganvo_ros.pose_file import read_poses
from sganvo_ros.vo.odometer import Odometer

FRAMES = 3


@pytest.fixture(scope="module")
def gray_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("gray")
    gray_sequence(root, FRAMES, (32, 16))
    return root


def _bag_images(bag):
    """``{topic: [(encoding, frame_id), ...]}`` of the image topics of a bag."""
    store, found = msgs.typestore(), {}
    with Reader(bag) as reader:
        for connection, _, raw in reader.messages():
            if connection.msgtype == msgs.IMAGE:
                message = store.deserialize_cdr(raw, connection.msgtype)
                entry = (message.encoding, message.header.frame_id)
                found.setdefault(connection.topic, []).append(entry)
    return found


def test_gray_folder_becomes_a_mono8_bag_read_back_as_its_frames(gray_root, tmp_path):
    bag = tmp_path / "gray_bag"
    assert kitti2bag([str(gray_root), "--sequence", "00", "--out", str(bag)]) == 0
    images = _bag_images(bag)
    assert images == {
        GRAY.topics.left_image: [("mono8", "camera_gray_left")] * FRAMES,
        GRAY.topics.right_image: [("mono8", "camera_gray_right")] * FRAMES,
    }
    assert GRAY.topics.left_image == "/kitti/camera_gray_left/image_rect"
    sequence = KittiSequence(gray_root, "00")
    frames = list(open_stereo_source(bag))  # no topics given: the gray ones are found
    assert len(frames) == FRAMES
    for frame in frames:
        name = f"{frame.index:06d}.png"
        left = read_rgb(sequence.folder / "image_0" / name)
        np.testing.assert_array_equal(frame.left, left)
        np.testing.assert_array_equal(frame.right, read_rgb(sequence.folder / "image_1" / name))
        assert frame.left.shape == (16, 32, 3)
        np.testing.assert_array_equal(frame.left[..., 0], frame.left[..., 2])
        np.testing.assert_array_equal(frame.intrinsics, sequence.calibration.left_intrinsics)
        assert frame.gt_pose is not None


def test_auto_reads_gray_where_only_gray_exists_and_says_so(gray_root, caplog):
    with caplog.at_level(logging.INFO):
        sequence = KittiSequence(gray_root, "00")
    assert sequence.cameras is GRAY
    assert "gray cameras 0, 1" in caplog.text
    # P0's own focal length, not P2's: the gray pair's calibration is read.
    p2 = read_calibration(sequence.folder / "calib.txt").p_left
    assert sequence.frame(0).intrinsics[0, 0] == pytest.approx(p2[0, 0] * GRAY_FOCAL_SCALE)
    assert sequence.depth(0) is None  # depth_2/ is camera 2's


def test_auto_prefers_colour_and_gray_picks_the_gray_pair(tmp_path):
    gray_sequence(tmp_path, 2, (32, 16), keep_color=True)
    colour = KittiSequence(tmp_path, "00")
    gray = KittiSequence(tmp_path, "00", cameras="gray")
    assert colour.cameras.name == "color" and gray.cameras.name == "gray"
    np.testing.assert_allclose(
        gray.calibration.left_intrinsics[0, 0],
        colour.calibration.left_intrinsics[0, 0] * GRAY_FOCAL_SCALE,
    )
    assert colour.depth(0) is not None and gray.depth(0) is None
    left = gray.frame(0).left
    np.testing.assert_array_equal(left[..., 0], left[..., 1])


def test_gray_asked_of_a_colour_folder_names_the_missing_folder(tmp_path):
    gray_sequence(tmp_path, 2, (32, 16), keep_color=True)
    for name in ("image_0", "image_1"):
        for path in (tmp_path / "sequences/00" / name).glob("*"):
            path.unlink()
        (tmp_path / "sequences/00" / name).rmdir()
    with pytest.raises(DataError, match="image_0: missing image folder"):
        KittiSequence(tmp_path, "00", cameras="gray")


def test_mono8_refuses_a_colour_image():
    image = np.zeros((4, 6, 3), np.uint8)
    image[..., 0] = 9
    with pytest.raises(DataError, match="mono8"):
        msgs.image_message(image, 0, "camera_gray_left", "mono8")


def test_odometer_gives_finite_poses_on_gray_frames(tmp_path):
    gray_sequence(tmp_path, FRAMES, (IMAGE_WIDTH, IMAGE_HEIGHT))
    odometer = Odometer(tiny_model())
    for frame in KittiSequence(tmp_path, "00").frames():
        estimate = odometer.step(
            frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
        )
        assert np.isfinite(estimate.t_odom_cam).all()
        assert np.isfinite(estimate.depth).all()


def test_eval_run_with_cameras_gray_steps_the_gray_pair(tmp_path):
    gray_sequence(tmp_path / "kitti", FRAMES, (IMAGE_WIDTH, IMAGE_HEIGHT), keep_color=True)
    checkpoint = make_checkpoint(tmp_path / "tiny.pt")
    out = tmp_path / "out"
    argv = ["run", "--checkpoint", str(checkpoint), "--bag", str(tmp_path / "kitti")]
    assert sganvo_eval(argv + ["--sequence", "00", "--cameras", "gray", "--out", str(out)]) == 0
    _, poses = read_poses(out / "trajectory.txt")
    odometer = Odometer.from_checkpoint(checkpoint)
    for frame, pose in zip(
        KittiSequence(tmp_path / "kitti", "00", "gray").frames(), poses, strict=True
    ):
        expected = odometer.step(
            frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
        )
        np.testing.assert_allclose(pose, expected.t_odom_cam, atol=1e-6)
