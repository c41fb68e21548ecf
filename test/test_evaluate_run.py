"""``sganvo-eval run``: the odometer over a KITTI folder or a bag, its files and its scores."""

import argparse
import json
import re

import numpy as np
import pytest
from vo_testkit import make_checkpoint, synthetic_drive

from sganvo_ros.covariance_file import read_covariances
from sganvo_ros.data import open_stereo_source
from sganvo_ros.data.kitti2bag import convert
from sganvo_ros.evaluate.cli import main
from sganvo_ros.evaluate.run import add_arguments
from sganvo_ros.pose_file import read_poses
from sganvo_ros.vo.network_precision import NETWORK_PRECISIONS
from sganvo_ros.vo.odometer import (
    ALIGNMENT_DIRECTIONS,
    FrameFailure,
    Odometer,
    OdometerConfig,
    OdometerInputError,
)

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
    covariance_frames, covariances = read_covariances(out / "covariance.txt")
    assert list(covariance_frames) == list(range(FRAMES)) and not covariances[0].any()
    odometer = Odometer.from_checkpoint(checkpoint)
    sources = open_stereo_source(root, "00")
    for frame, pose, covariance in zip(sources, poses, covariances, strict=True):
        estimate = odometer.step(
            frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
        )
        np.testing.assert_allclose(pose, estimate.t_odom_cam, atol=1e-8)
        np.testing.assert_allclose(covariance, estimate.step_covariance, rtol=1e-9, atol=0)
    assert len(list((out / "depth").glob("*.png"))) == FRAMES
    assert len((out / "times.txt").read_text().split()) == FRAMES
    assert (out / "top_view.png").stat().st_size > 0
    report = json.loads((out / "metrics.json").read_text())
    assert report["frames"] == FRAMES
    assert report["odometry"]["ate_m"] > 0
    assert report["depth"]["images"] == FRAMES and report["depth"]["abs_rel"] > 0
    consistency = report["covariance_consistency"]
    assert consistency["frames"] == FRAMES - 1 and consistency["unscored"]["first"] == 1
    assert all(consistency[part]["mean_nees"] > 0 for part in ("full", "translation", "rotation"))
    table = capsys.readouterr().out
    assert "ATE m" in table and "Abs Rel" in table and "yaw corr" in table and "NEES" in table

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
    assert network["reversal"] is None  # off by default: a second pass


def test_reversal_every_runs_the_network_alone_on_pairs_both_ways(inputs, tmp_path):
    """What ``reversal_agreement`` gives on the same frames, streamed from the source."""
    from sganvo_ros.data.kitti import KittiSequence
    from sganvo_ros.evaluate.reversal import reversal_agreement

    checkpoint, root, _ = inputs
    out = tmp_path / "out"
    args = ["run", "--checkpoint", str(checkpoint), "--bag", str(root), "--sequence", "00"]
    assert main([*args, "--out", str(out), "--reversal-every", "3"]) == 0
    reversal = json.loads((out / "metrics.json").read_text())["network"]["reversal"]
    sequence = KittiSequence(root, "00")
    network_alone = OdometerConfig(refine_iterations=0, stereo_depth=False)
    expected = reversal_agreement(
        Odometer.from_checkpoint(checkpoint, config=network_alone),
        list(sequence.frames()),
        sequence.poses,
        every=3,
    ).to_dict()
    assert reversal["pairs"] == len(range(1, FRAMES, 3)) == expected["pairs"]
    for name, value in expected.items():
        assert reversal[name] == pytest.approx(value, abs=1e-9), name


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


def _failing_on(monkeypatch, frames: set[int], error: Exception) -> None:
    """Make the odometer's steps number ``frames`` (0-based) raise ``error``, untouched."""
    step, calls = Odometer.step, []

    def flaky(self, *args, **kwargs):
        calls.append(None)
        if len(calls) - 1 in frames:
            raise error
        return step(self, *args, **kwargs)

    monkeypatch.setattr(Odometer, "step", flaky)


def test_failed_frames_are_counted_and_left_out_of_every_score(
    inputs, tmp_path, capsys, monkeypatch
):
    checkpoint, root, _ = inputs
    _failing_on(monkeypatch, {3, 4}, FrameFailure("non-finite motion"))
    out = tmp_path / "out"
    argv = ["run", "--checkpoint", str(checkpoint), "--bag", str(root), "--sequence", "00"]
    assert main([*argv, "--out", str(out)]) == 0
    frames, _ = read_poses(out / "trajectory.txt")
    kept = [f for f in range(FRAMES) if f not in (3, 4)]
    assert frames.tolist() == kept  # indexed form: the failed frames have no line
    assert len(read_poses(out / "trajectory_network.txt")[0]) == FRAMES - 2
    assert read_covariances(out / "covariance.txt")[0].tolist() == kept  # line for line
    assert len((out / "times.txt").read_text().split()) == FRAMES - 2
    assert len(list((out / "depth").glob("*.png"))) == FRAMES - 2
    report = json.loads((out / "metrics.json").read_text())
    assert report["frames"] == FRAMES and report["failed_frames"] == 2
    assert report["failed_frame_indices"] == [3, 4]
    # frame 5's motion starts from frame 2, the last one the odometer took, and is scored so
    assert report["covariance_consistency"]["frames"] == FRAMES - 3
    for part in (report, report["network"]):
        assert part["odometry"]["missing_frames"] == 2
        assert part["odometry"]["evaluated_frames"] == FRAMES - 2
        assert part["depth"]["images"] == FRAMES - 2
    header, _, odometer_row, network_row = capsys.readouterr().out.splitlines()[:4]
    cells = [re.split(r"\s{2,}", line.strip()) for line in (header, odometer_row, network_row)]
    column = cells[0].index("failed") + 1  # the name column has no header
    assert cells[1][column] == cells[2][column] == "2"


def test_a_run_that_fails_part_way_leaves_no_output(inputs, tmp_path, capsys, monkeypatch):
    checkpoint, root, _ = inputs
    _failing_on(monkeypatch, {6}, OdometerInputError("frame 6: stamp goes backwards"))
    out = tmp_path / "out"
    argv = ["run", "--checkpoint", str(checkpoint), "--bag", str(root), "--sequence", "00"]
    assert main([*argv, "--out", str(out)]) == 2
    assert "stamp goes backwards" in capsys.readouterr().err
    assert not out.exists()  # the depth PNGs of frames 0-5 were staged, then dropped
    assert list(tmp_path.iterdir()) == []


def test_a_run_in_which_every_frame_failed_is_an_error_not_a_score(
    inputs, tmp_path, capsys, monkeypatch
):
    checkpoint, root, _ = inputs
    _failing_on(monkeypatch, set(range(FRAMES)), FrameFailure("non-finite motion"))
    out = tmp_path / "out"
    argv = ["run", "--checkpoint", str(checkpoint), "--bag", str(root), "--sequence", "00"]
    assert main([*argv, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert "ATE" not in captured.out
    err = [line for line in captured.err.splitlines() if "error:" in line]  # not tqdm's
    assert len(err) == 1 and f"{root}: the odometer failed on all {FRAMES} frames" in err[0]
    assert not out.exists()


def test_the_alignment_options_reach_the_odometer(inputs, tmp_path, monkeypatch):
    checkpoint, root, _ = inputs
    seen = []
    step = Odometer.step

    def recording(self, *args, **kwargs):
        seen.append(self.config)
        return step(self, *args, **kwargs)

    monkeypatch.setattr(Odometer, "step", recording)
    args = ["run", "--checkpoint", str(checkpoint), "--bag", str(root), "--sequence", "00"]
    options = ["--align-width", "144", "--refine-finest-level", "1"]
    options += ["--refine-full-size-iterations", "5"]
    options += ["--keyframe-max-flow-px", "0", "--slow-blur-px", "2.5"]
    options += ["--alignment-directions", "forward", "--no-ground-floor"]
    options += ["--refine-occlusion-px", "0.5", "--network-precision", "float32"]
    assert main(args + options + ["--out", str(tmp_path / "out")]) == 0
    assert seen[0].ground_floor is False
    assert seen[0].align_width == 144 and seen[0].refine_finest_level == 1
    assert seen[0].refine_full_size_iterations == 5
    assert seen[0].keyframe_max_flow_px == 0.0 and seen[0].slow_blur_px == 2.5
    assert seen[0].alignment_directions == "forward"
    assert seen[0].refine_occlusion_px == 0.5 and seen[0].network_precision == "float32"


def test_the_spelt_out_alignment_directions_are_the_odometers():
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    (action,) = [a for a in parser._actions if a.dest == "alignment_directions"]
    assert tuple(action.choices) == ALIGNMENT_DIRECTIONS
    (action,) = [a for a in parser._actions if a.dest == "network_precision"]
    assert tuple(action.choices) == NETWORK_PRECISIONS


def test_a_refinement_level_beyond_the_pyramid_is_one_error_line(inputs, tmp_path, capsys):
    checkpoint, root, _ = inputs
    args = ["run", "--checkpoint", str(checkpoint), "--bag", str(root), "--sequence", "00"]
    assert main(args + ["--refine-finest-level", "7", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")


def test_threads_sets_the_libraries_thread_counts(inputs, tmp_path, monkeypatch):
    checkpoint, root, _ = inputs
    import cv2
    import torch

    calls = []
    monkeypatch.setattr(torch, "set_num_threads", lambda n: calls.append(("torch", n)))
    monkeypatch.setattr(cv2, "setNumThreads", lambda n: calls.append(("cv2", n)))
    args = ["run", "--checkpoint", str(checkpoint), "--bag", str(root), "--sequence", "00"]
    assert main(args + ["--threads", "1", "--out", str(tmp_path / "out")]) == 0
    assert calls == [("torch", 1), ("cv2", 1)]
    calls.clear()
    assert main(args + ["--out", str(tmp_path / "out2")]) == 0
    assert calls == []  # 0, the default, leaves the libraries' own choice
