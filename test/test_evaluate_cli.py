"""``sganvo-eval`` end to end, in process: tables, JSON, plots and one-line errors."""

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from sganvo_ros.evaluate.cli import SUBCOMMANDS, build_parser, main
from sganvo_ros.pose_file import write_poses

SHARED_POSES = Path(__file__).resolve().parents[2] / "shared/data/kitti_odometry_gt_poses"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _drive(frames: int, turn: float) -> np.ndarray:
    poses = [np.eye(4)]
    for k in range(frames - 1):
        step = np.eye(4)
        angle = turn * math.sin(k / 30.0)
        step[:3, :3] = [
            [math.cos(angle), 0, math.sin(angle)],
            [0, 1, 0],
            [-math.sin(angle), 0, math.cos(angle)],
        ]
        step[2, 3] = 1.3
        poses.append(poses[-1] @ step)
    return np.array(poses)


@pytest.fixture
def folders(tmp_path):
    gt, result = tmp_path / "gt", tmp_path / "result"
    for name, frames in (("00", 700), ("01", 300)):
        truth = _drive(frames, 0.002)
        write_poses(gt / f"{name}.txt", truth)
        estimate = truth.copy()
        estimate[:, :3, 3] *= 1.05
        write_poses(result / f"{name}.txt", estimate)
    return gt, result


def test_subcommands_come_from_the_table():
    assert [s.name for s in SUBCOMMANDS] == ["odometry", "snippets", "depth", "run"]
    assert build_parser().parse_args(["depth", "--gt", "a", "--pred", "b"]).command == "depth"


def test_odometry_prints_a_table_and_writes_json_and_plots(folders, tmp_path, capsys):
    gt, result = folders
    out = tmp_path / "out"
    assert main(["odometry", "--gt", str(gt), "--result", str(result), "--out", str(out)]) == 0
    table = capsys.readouterr().out
    lines = table.splitlines()
    assert lines[0] == "alignment: none"
    assert "t_rel %" in lines[1]
    assert [line.split()[0] for line in lines[3:]] == ["00", "01", "all"]
    report = json.loads((out / "odometry.json").read_text())
    assert set(report["sequences"]) == {"00", "01"}
    assert report["config"]["alignment"] == "none"
    # A 5 % scale error is a 5 % drift on a path this nearly straight.
    assert report["pooled"]["t_rel_percent"] == pytest.approx(5.0, rel=0.01)
    for name in ("00_top_view.png", "00_segment_errors.png", "01_top_view.png"):
        assert (out / name).read_bytes()[:8] == PNG_MAGIC
    assert (out / "all_segment_errors.png").is_file()


def test_odometry_json_to_stdout_with_alignment_and_seqs(folders, capsys):
    gt, result = folders
    argv = ["odometry", "--gt", str(gt), "--result", str(result), "--align", "scale"]
    assert main([*argv, "--seqs", "1", "--json", "-"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert list(report["sequences"]) == ["01"]
    assert report["sequences"]["01"]["alignment"]["scale"] == pytest.approx(1 / 1.05, rel=1e-6)
    assert report["pooled"]["t_rel_percent"] == pytest.approx(0.0, abs=1e-4)


def test_odometry_on_single_files_writes_json_path(folders, tmp_path, capsys):
    gt, result = folders
    report_path = tmp_path / "r.json"
    argv = ["odometry", "--gt", str(gt / "01.txt"), "--result", str(result / "01.txt")]
    assert main([*argv, "--json", str(report_path)]) == 0
    assert "01" in capsys.readouterr().out
    assert list(json.loads(report_path.read_text())["sequences"]) == ["01"]


@pytest.mark.skipif(not (SHARED_POSES / "04.txt").is_file(), reason="KITTI poses not available")
def test_odometry_on_the_kitti_folder(capsys):
    argv = ["odometry", "--gt", str(SHARED_POSES), "--result", str(SHARED_POSES)]
    assert main([*argv, "--seqs", "04", "--json", "-"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["sequences"]["04"]["gt_frames"] == 271
    assert report["pooled"]["t_rel_percent"] == pytest.approx(0.0, abs=1e-9)


def test_bad_input_is_one_error_line(folders, tmp_path, capsys):
    gt, _ = folders
    bad = tmp_path / "00.txt"
    bad.write_text("1 0 0 0 0 1 0 0 0 0 1 0\nnot a pose\n")
    assert main(["odometry", "--gt", str(gt), "--result", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "00.txt:2:" in err
    assert len(err.strip().splitlines()) == 1

    longer = tmp_path / "long" / "01.txt"
    write_poses(longer, _drive(301, 0.002))
    assert main(["snippets", "--gt", str(gt), "--result", str(longer)]) == 2
    assert "longer than its ground truth" in capsys.readouterr().err


def test_nan_poses_show_in_the_table(folders, tmp_path, capsys):
    gt, result = folders
    poses = _drive(300, 0.002)
    poses[10] = np.nan
    write_poses(tmp_path / "nan" / "01.txt", poses)
    argv = ["odometry", "--gt", str(gt), "--result", str(tmp_path / "nan")]
    assert main([*argv, "--json", "-"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["sequences"]["01"]["nan_frames"] == [10]
    assert report["pooled"]["nan_poses"] == 1
    assert main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    column = lines[1].split().index("non-finite")
    assert [line.split()[column] for line in lines[3:]] == ["1", "1"]  # 01 and all


def test_a_result_with_no_finite_pose_is_an_error(folders, tmp_path, capsys):
    gt, _ = folders
    write_poses(tmp_path / "nan" / "01.txt", np.full((300, 4, 4), np.nan))
    for subcommand in ("odometry", "snippets"):
        argv = [subcommand, "--gt", str(gt), "--result", str(tmp_path / "nan")]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "01.txt has no finite pose" in err[0]


def test_depth_counts_images_without_ground_truth(tmp_path, capsys):
    np.savez(tmp_path / "gt.npz", a=np.full((4, 6), 5.0), b=np.zeros((4, 6)))
    np.savez(tmp_path / "pred.npz", a=np.full((4, 6), 5.0), b=np.full((4, 6), 5.0))
    argv = ["depth", "--gt", str(tmp_path / "gt.npz"), "--pred", str(tmp_path / "pred.npz")]
    assert main([*argv, "--no-garg-crop"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[2].split()[:2] == ["1", "1"]  # one image scored, one without ground truth


def test_snippets_table_and_json(folders, tmp_path, capsys):
    gt, result = folders
    out = tmp_path / "snip"
    assert main(["snippets", "--gt", str(gt), "--result", str(result), "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "snippet length: 5"
    assert [line.split()[0] for line in lines[3:]] == ["00", "01", "all"]
    report = json.loads((out / "snippets.json").read_text())
    assert report["pooled"]["snippets"] == 696 + 296
    assert report["pooled"]["ate_mean_m"] == pytest.approx(0.0, abs=1e-6)


def test_depth_table_and_json(tmp_path, capsys):
    (tmp_path / "gt").mkdir()
    (tmp_path / "pred").mkdir()
    for name in ("000000", "000001"):
        cv2.imwrite(str(tmp_path / "gt" / f"{name}.png"), np.full((40, 60), 2560, np.uint16))
        np.save(tmp_path / "pred" / f"{name}.npy", np.full((20, 30), 8.0, np.float32))
    out = tmp_path / "out"
    argv = ["depth", "--gt", str(tmp_path / "gt"), "--pred", str(tmp_path / "pred")]
    assert main([*argv, "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "Abs Rel" in lines[0] and "no gt" in lines[0]
    assert lines[2].split()[:3] == ["2", "0", "0.2000"]
    report = json.loads((out / "depth.json").read_text())
    assert report["abs_rel"] == pytest.approx(0.2)
    assert report["config"]["garg_crop"] is True

    assert main([*argv, "--median-scaling", "--no-garg-crop", "--json", "-"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["abs_rel"] == pytest.approx(0.0, abs=1e-6)
    assert report["median_scaling"]["ratio_median"] == pytest.approx(1.25)


def test_depth_error_for_a_missing_folder(tmp_path, capsys):
    argv = ["depth", "--gt", str(tmp_path / "none"), "--pred", str(tmp_path)]
    assert main(argv) == 2
    assert capsys.readouterr().err.startswith("error: ")
