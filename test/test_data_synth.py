"""The synthetic drives: KITTI layout, determinism, photometric consistency, trajectories."""

from pathlib import Path

import numpy as np
import pytest
from photometric_testkit import stereo_error, temporal_error

from sganvo_ros.data import synth as synth_module
from sganvo_ros.data.camera_rig import KITTI_BASELINE_M, kitti_rig
from sganvo_ros.data.depth_png import read_depth_png, write_depth_png
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.synth import main, synthesize
from sganvo_ros.data.synth_drive import random_drive, rotation_y, trajectory_drive
from sganvo_ros.data.synth_world import GROUND, SynthWorld
from sganvo_ros.pose_file import read_poses, write_poses

SHARED_POSES = Path(__file__).resolve().parents[2] / "shared/data/kitti_odometry_gt_poses"
MAX_PHOTOMETRIC_ERROR = 0.02


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth")
    synthesize(root, "00", frames=8, size=(416, 128), seed=3)
    return KittiSequence(root, "00")


def test_writes_the_kitti_odometry_layout(drive):
    folder = drive.folder
    for name in ("image_2", "image_3", "depth_2"):
        assert sorted(p.name for p in (folder / name).iterdir())[:2] == [
            "000000.png",
            "000001.png",
        ]
        assert len(list((folder / name).iterdir())) == 8
    rig = kitti_rig(416, 128)
    np.testing.assert_allclose(drive.calibration.left_intrinsics, rig.intrinsics, rtol=1e-11)
    assert drive.calibration.baseline == pytest.approx(KITTI_BASELINE_M, abs=1e-9)
    np.testing.assert_allclose(drive.times, np.arange(8) * 0.1, atol=1e-12)
    assert drive.poses.shape == (8, 4, 4)
    np.testing.assert_allclose(drive.poses[0], np.eye(4), atol=1e-12)
    frame = drive.frame(3)
    assert frame.left.shape == (128, 416, 3) and frame.left.dtype == np.uint8
    depth = drive.depth(3)
    assert depth.shape == (128, 416) and (depth == 0).any() and depth.max() > 20


def test_same_seed_same_files_and_other_seed_other_drive(tmp_path):
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        synthesize(tmp_path / name, "00", frames=3, size=(208, 64), seed=seed)
    files = [p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file()]
    for rel in files:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    left = "sequences/00/image_2/000002.png"
    assert (tmp_path / "a" / left).read_bytes() != (tmp_path / "c" / left).read_bytes()


def test_right_view_warped_with_depth_and_baseline_reproduces_left(drive):
    for i in (1, 4, 7):
        frame = drive.frame(i)
        error = stereo_error(
            frame.left, frame.right, drive.depth(i), frame.intrinsics, frame.baseline
        )
        assert error < MAX_PHOTOMETRIC_ERROR


def test_previous_frame_warped_with_depth_and_pose_reproduces_current(drive):
    for i in (1, 4, 7):
        prev_from_cur = np.linalg.inv(drive.poses[i - 1]) @ drive.poses[i]
        error = temporal_error(
            drive.frame(i - 1).left,
            drive.frame(i).left,
            drive.depth(i - 1),
            drive.depth(i),
            prev_from_cur,
            drive.calibration.left_intrinsics,
        )
        assert error < MAX_PHOTOMETRIC_ERROR


def _min_object_distance(world: SynthWorld, positions: np.ndarray) -> float:
    faces = world.faces
    objects = faces.material != GROUND
    corners = np.concatenate(
        [faces.v0[objects], (faces.v0 + faces.e1)[objects], (faces.v0 + faces.e2)[objects]]
    )
    xz = positions[:, [0, 2]]
    d = np.linalg.norm(corners[:, None, [0, 2]] - xz[None], axis=2)
    return float(d.min())


def test_random_drive_is_smooth_and_objects_stay_off_the_road():
    drive = random_drive(300, seed=4)
    steps = np.linalg.norm(np.diff(drive.poses[:, :3, 3], axis=0), axis=1)
    speeds = steps * 10.0
    assert 3.0 < speeds.min() and speeds.max() < 14.0
    assert np.abs(np.diff(speeds)).max() * 10.0 < 1.6  # m/s^2, chords a little off arcs
    headings = np.arctan2(drive.poses[:, 0, 2], drive.poses[:, 2, 2])
    assert np.ptp(np.unwrap(headings)) > np.radians(20)  # it turns
    world = SynthWorld.build(drive.path, seed=4)
    assert _min_object_distance(world, drive.poses[:, :3, 3]) > 2.5


@pytest.mark.skipif(not (SHARED_POSES / "09.txt").is_file(), reason="no shared KITTI poses")
def test_drive_along_a_kitti_trajectory_keeps_its_poses(tmp_path):
    _, expected = read_poses(SHARED_POSES / "09.txt")
    assert (
        main(
            [
                "--out",
                str(tmp_path),
                "--frames",
                "12",
                "--size",
                "208x64",
                "--trajectory",
                str(SHARED_POSES / "09.txt"),
            ]
        )
        == 0
    )
    _, written = read_poses(tmp_path / "poses/00.txt")
    np.testing.assert_array_equal(written, expected[:12])
    drive = trajectory_drive(expected[:400])
    world = SynthWorld.build(drive.path, seed=0)
    assert _min_object_distance(world, expected[:400, :3, 3]) > 2.5


def test_depth_png_round_trip(tmp_path):
    depth = np.array([[0.0, 1.0, 80.123], [300.0, np.nan, 0.001]], dtype=np.float32)
    write_depth_png(tmp_path / "d.png", depth)
    back = read_depth_png(tmp_path / "d.png")
    assert back.dtype == np.float32
    np.testing.assert_array_equal(back[0], [0.0, 1.0, np.round(80.123 * 256) / 256])
    assert back[1].tolist() == [0.0, 0.0, 0.0]


def test_an_interrupted_render_leaves_no_sequence_behind(tmp_path, monkeypatch):
    """Frame 2 of 3 fails: no sequence folder, no poses file, no hidden partial folder."""
    written = []

    def fail_on_the_second(path, depth):
        written.append(path)
        if len(written) == 2:
            raise KeyboardInterrupt
        write_depth_png(path, depth)

    monkeypatch.setattr(synth_module, "write_depth_png", fail_on_the_second)
    with pytest.raises(KeyboardInterrupt):
        synthesize(tmp_path, "00", frames=3, size=(32, 16))
    assert list((tmp_path / "sequences").iterdir()) == []
    assert not (tmp_path / "poses" / "00.txt").exists()
    monkeypatch.undo()
    folder = synthesize(tmp_path, "00", frames=3, size=(32, 16))  # the same call now works
    assert len(KittiSequence(tmp_path, "00")) == 3 and folder == tmp_path / "sequences" / "00"


def test_cli_rejects_short_trajectory_and_existing_output(tmp_path, capsys):
    write_poses(tmp_path / "short.txt", np.tile(np.eye(4), (3, 1, 1)))
    assert (
        main(
            [
                "--out",
                str(tmp_path / "o"),
                "--frames",
                "5",
                "--trajectory",
                str(tmp_path / "short.txt"),
            ]
        )
        == 2
    )
    assert "has 3 poses" in capsys.readouterr().err
    assert main(["--out", str(tmp_path / "p"), "--frames", "1", "--size", "64x32"]) == 0
    assert main(["--out", str(tmp_path / "p"), "--frames", "1", "--size", "64x32"]) == 2
    assert "not empty" in capsys.readouterr().err


def test_start_drives_a_stretch_of_a_trajectory_from_the_origin(tmp_path, capsys):
    """``--start`` rebases the stretch, so it starts at the origin like a KITTI sequence."""
    turn = np.tile(np.eye(4), (8, 1, 1))
    turn[:, 2, 3] = np.arange(8.0)  # one metre forward a frame
    turn[4:, :3, :3] = rotation_y(0.3)
    write_poses(tmp_path / "trajectory.txt", turn)
    args = ["--frames", "3", "--size", "64x32", "--trajectory", str(tmp_path / "trajectory.txt")]
    assert main(["--out", str(tmp_path / "o"), "--start", "3", *args]) == 0
    _, written = read_poses(tmp_path / "o" / "poses/00.txt")
    np.testing.assert_allclose(written[0], np.eye(4), atol=1e-12)
    expected = np.linalg.inv(turn[3]) @ turn[3:6]
    np.testing.assert_allclose(written, expected, atol=1e-12)
    assert main(["--out", str(tmp_path / "p"), "--start", "6", *args]) == 2
    assert "3 frames from 6" in capsys.readouterr().err
    assert main(["--out", str(tmp_path / "q"), "--start", "2", "--frames", "3"]) == 2
    assert "--start needs --trajectory" in capsys.readouterr().err
