"""KITTI pose files: both forms, round trips and errors that name file and line."""

from pathlib import Path

import numpy as np
import pytest

from sganvo_ros.pose_file import PoseFileError, read_poses, write_poses

SHARED_POSES = Path(__file__).resolve().parents[2] / "shared/data/kitti_odometry_gt_poses"
IDENTITY = "1 0 0 0 0 1 0 0 0 0 1 0"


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
        (f"{IDENTITY}\n0 {IDENTITY}\n", ":2: mixes"),
        ("0 " * 11 + "x\n", ":1: not a number"),
        ("", "no poses"),
        (f"1.5 {IDENTITY}\n", ":1: frame index"),
        (f"1e300 {IDENTITY}\n", ":1: frame index"),
        (f"3 {IDENTITY}\n2 {IDENTITY}\n", ":2: frame indices must increase"),
        (f"{IDENTITY}\n1 0 0 1e308 0 1 0 0 0 0 1 0\n", ":2: position .* beyond"),
        (f"{IDENTITY}\n" + "0 " * 12 + "\n", ":2: the rotation part .* not a rotation"),
        ("2 0 0 0 0 2 0 0 0 0 2 0\n", ":1: .*not a rotation \\(an entry of 2"),
        ("1e308 0 0 0 0 1 0 0 0 0 1 0\n", ":1: .*not a rotation"),
        ("1 0 0 0 0 1 0 0 0 0 -1 0\n", ":1: .*not a rotation .*det -1"),
    ],
)
def test_malformed_files_name_file_and_line(tmp_path, text, message):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(PoseFileError, match=message) as err:
        read_poses(path)
    assert str(path) in str(err.value)


def test_non_utf8_file_names_file_and_line(tmp_path):
    path = tmp_path / "latin1.txt"
    path.write_bytes(f"{IDENTITY}\n".encode() + b"1 0 0 0 0 1 0 0 0 0 1 0 \xe9\n")
    with pytest.raises(PoseFileError, match=r"latin1\.txt:2: not a text pose file") as err:
        read_poses(path)
    assert str(path) in str(err.value)


def test_rounded_rotations_and_a_byte_order_mark_are_accepted(tmp_path):
    path = tmp_path / "rounded.txt"
    path.write_text("\ufeff1.0001 0 0 5 0 0.9999 0 0 0 0 1 -3\n")
    _, poses = read_poses(path)
    assert poses[0, 0, 3] == 5.0


def test_missing_file(tmp_path):
    with pytest.raises(PoseFileError, match="cannot read"):
        read_poses(tmp_path / "none.txt")


def test_non_finite_poses_are_kept(tmp_path):
    path = tmp_path / "nan.txt"
    path.write_text("nan " * 12 + "\n" + "1 0 0 1e309 0 1 0 0 0 0 1 0\n")
    _, poses = read_poses(path)
    assert np.isnan(poses[0, :3]).all()
    assert np.isinf(poses[1, 0, 3])  # 1e309 overflows to inf: a failed frame, counted later


@pytest.mark.skipif(not SHARED_POSES.is_dir(), reason="../shared is absent")
def test_reads_real_kitti_sequence():
    frames, poses = read_poses(SHARED_POSES / "09.txt")
    assert len(frames) == 1591
    np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-6)
