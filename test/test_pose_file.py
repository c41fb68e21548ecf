"""KITTI pose files: both forms, round trips and errors that name file and line."""

from pathlib import Path

import numpy as np
import pytest

from sganvo_ros.pose_file import PoseFileError, read_poses, write_poses

SHARED_POSES = Path(__file__).resolve().parents[2] / "shared/data/kitti_odometry_gt_poses"


def _random_poses(n: int) -> np.ndarray:
    rng = np.random.default_rng(1)
    poses = np.tile(np.eye(4), (n, 1, 1))
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    poses[:, :3, :3] = q
    poses[:, :3, 3] = rng.normal(size=(n, 3)) * 100
    return poses


def test_round_trip_plain_form(tmp_path):
    poses = _random_poses(5)
    write_poses(tmp_path / "a.txt", poses)
    frames, back = read_poses(tmp_path / "a.txt")
    assert frames.tolist() == [0, 1, 2, 3, 4]
    np.testing.assert_allclose(back, poses, rtol=1e-9, atol=1e-9)


def test_round_trip_indexed_form_with_gaps(tmp_path):
    poses = _random_poses(3)
    write_poses(tmp_path / "b.txt", poses, frames=np.array([0, 4, 9]))
    frames, back = read_poses(tmp_path / "b.txt")
    assert frames.tolist() == [0, 4, 9]
    np.testing.assert_allclose(back, poses, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    "text, message",
    [
        ("1 2 3\n", ":1: expected 12 numbers"),
        ("0 " * 12 + "\n" + "0 " * 13 + "\n", ":2: mixes"),
        ("0 " * 11 + "x\n", ":1: not a number"),
        ("", "no poses"),
        ("1.5 " + "0 " * 12 + "\n", ":1: frame index"),
        ("3 " + "0 " * 12 + "\n" + "2 " + "0 " * 12 + "\n", "must increase"),
    ],
)
def test_malformed_files_name_file_and_line(tmp_path, text, message):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(PoseFileError, match=message) as err:
        read_poses(path)
    assert str(path) in str(err.value)


def test_missing_file(tmp_path):
    with pytest.raises(PoseFileError, match="cannot read"):
        read_poses(tmp_path / "none.txt")


def test_nan_poses_are_kept(tmp_path):
    path = tmp_path / "nan.txt"
    path.write_text("nan " * 12 + "\n")
    _, poses = read_poses(path)
    assert np.isnan(poses[0, :3]).all()


@pytest.mark.skipif(not SHARED_POSES.is_dir(), reason="../shared is absent")
def test_reads_real_kitti_sequence():
    frames, poses = read_poses(SHARED_POSES / "09.txt")
    assert len(frames) == 1591
    np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-6)
