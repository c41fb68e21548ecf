"""``sganvo-eval run``: the odometer over a KITTI folder or a bag, its files and its scores."""

import json

import numpy as np
import pytest
from vo_testkit import make_checkpoint, synthetic_drive

from sganvo_ros.data import open_stereo_source
from sganvo_ros.data.kitti2bag import convert
from sganvo_ros.evaluate.cli import main
from sganvo_ros.odometer import Odometer, OdometerConfig
from sganvo_ros.pose_file import read_poses

FRAMES = 12


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("run")
    root = synthetic_drive(folder / "kitti", FRAMES)
    convert(root, "00", folder / "bag")
    return make_checkpoint(folder / "tiny.pt"), root, folder / "bag"


def test_kitti_folder_gives_trajectory_depth_and_scores(inputs, tmp_path, capsys):
    checkpoint, root, _ = inputs
    out = tmp_path / "out"
    assert (
        main(
            ["run", "--checkpoint", str(checkpoint), "--bag", str(root)]
            + ["--sequence", "00", "--out", str(out)]
        )
        == 0
    )
    frames, poses = read_poses(out / "trajectory.txt")
    assert list(frames) == list(range(FRAMES))
    odometer = Odometer.from_checkpoint(checkpoint)
    for frame, pose in zip(open_stereo_source(root, "00"), poses, strict=True):
        estimate = odometer.step(
            frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
        )
        np.testing.assert_allclose(pose, estimate.t_odom_cam, atol=1e-8)
    assert len(list((out / "depth").glob("*.png"))) == FRAMES
    assert len((out / "times.txt").read_text().split()) == FRAMES
    assert (out / "top_view.png").stat().st_size > 0
    report = json.loads((out / "metrics.json").read_text())
    assert report["frames"] == FRAMES
    assert report["odometry"]["ate_m"] > 0
    assert report["depth"]["images"] == FRAMES and report["depth"]["abs_rel"] > 0
    table = capsys.readouterr().out
    assert "ATE m" in table and "Abs Rel" in table and "yaw corr" in table

    # The network alone, scored in the same pass: what refine_iterations 0 gives.
    _, network_poses = read_poses(out / "trajectory_network.txt")
    raw = Odometer.from_checkpoint(checkpoint, config=OdometerConfig(refine_iterations=0))
    for frame, pose in zip(open_stereo_source(root, "00"), network_poses, strict=True):
        estimate = raw.step(
            frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
        )
        np.testing.assert_allclose(pose, estimate.t_odom_cam, atol=1e-8)
    network = report["network"]
    assert network["odometry"]["ate_m"] > 0 and network["motion"]["frames"] == FRAMES - 1
    assert network["depth"]["images"] == FRAMES
    assert "network alone" in table


def test_bag_gives_the_same_trajectory_as_its_kitti_folder(inputs, tmp_path):
    checkpoint, root, bag = inputs
    for source, extra, out in (
        (root, ["--sequence", "00"], tmp_path / "kitti"),
        (bag, [], tmp_path / "bag"),
    ):
        args = ["run", "--checkpoint", str(checkpoint), "--bag", str(source), "--out", str(out)]
        assert main(args + extra + ["--depth-every", "5"]) == 0
    np.testing.assert_allclose(
        read_poses(tmp_path / "bag" / "trajectory.txt")[1],
        read_poses(tmp_path / "kitti" / "trajectory.txt")[1],
        atol=1e-9,
    )
    assert len(list((tmp_path / "bag" / "depth").glob("*.png"))) == 3  # frames 0, 5, 10
    report = json.loads((tmp_path / "bag" / "metrics.json").read_text())
    assert report["depth"] is None  # a bag carries no depth ground truth
    assert report["odometry"]["gt_frames"] == FRAMES  # but poses, on the odometry topic


def test_bad_checkpoint_is_one_error_line(inputs, tmp_path, capsys):
    _, root, _ = inputs
    missing = tmp_path / "missing.pt"
    args = ["run", "--checkpoint", str(missing), "--bag", str(root), "--sequence", "00"]
    assert main(args + ["--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "missing.pt" in err[0]
