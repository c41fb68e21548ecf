"""``bench/compare.py`` scores any KITTI folder: no ``depth_2/``, no poses, gray images."""

import argparse
import shutil
import sys
from pathlib import Path

import pytest
from kitti_testkit import gray_sequence
from vo_testkit import make_checkpoint

from sganvo_ros.data.synth import synthesize

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import compare  # noqa: E402

FRAMES, SIZE = 6, (64, 32)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return str(make_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.pt"))


def _row(sequence, method, checkpoint, tmp_path):
    trajectory = tmp_path / f"{method}.txt"
    figures = compare.run_method(method, sequence, checkpoint, trajectory)
    return {
        "drive": sequence.name,
        "method": method,
        **figures,
        **compare.score(sequence, trajectory),
    }


def test_colour_folder_without_depth_or_poses_scores_dashes_but_frames_per_s(tmp_path, checkpoint):
    synthesize(tmp_path / "kitti", "04", FRAMES, SIZE, seed=3)
    shutil.rmtree(tmp_path / "kitti" / "sequences" / "04" / "depth_2")
    (tmp_path / "kitti" / "poses" / "04.txt").unlink()
    sequence = compare.parse_kitti(f"{tmp_path / 'kitti'}:04")
    rows = [_row(sequence, method, checkpoint, tmp_path) for method in ("sganvo", "peer")]
    assert all(row["depth"] is None and row["odometry"] is None for row in rows)
    table = compare.markdown(rows)
    for line in table.splitlines()[2:]:
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        assert cells[0] == sequence.name == f"{tmp_path / 'kitti'}:04"
        assert cells[2:8] == ["-"] * 6
        assert float(cells[8]) > 0  # frames/s still shows


def test_gray_folder_scores_its_trajectory(tmp_path, checkpoint):
    gray_sequence(tmp_path / "gray", FRAMES, SIZE)
    sequence = compare.parse_kitti(f"{tmp_path / 'gray'}:00")
    row = _row(sequence, "network", checkpoint, tmp_path)
    assert row["depth"] is None  # depth_2/ is the colour camera's
    assert row["odometry"]["ate_m"] is not None


def test_colour_folder_with_depth_scores_it(tmp_path, checkpoint):
    synthesize(tmp_path / "kitti", "00", FRAMES, SIZE, seed=3)
    row = _row(compare.Sequence("synth", tmp_path / "kitti"), "sganvo", checkpoint, tmp_path)
    assert row["depth"]["abs_rel"] > 0


@pytest.mark.parametrize("text", ["no-colon", "/nonexistent:00"])
def test_kitti_option_refuses_a_missing_sequence(text):
    with pytest.raises(compare.argparse.ArgumentTypeError):
        compare.parse_kitti(text)


def test_a_variant_row_runs_the_odometer_with_its_settings(tmp_path, checkpoint):
    synthesize(tmp_path / "kitti", "00", FRAMES, SIZE, seed=3)
    sequence = compare.parse_kitti(f"{tmp_path / 'kitti'}:00")
    assert compare.parse_variant("align_width=832,stereo_matcher=block") == {
        "align_width": 832,
        "stereo_matcher": "block",
    }
    row = _row(sequence, "sganvo:refine_iterations=0,stereo_depth=false", checkpoint, tmp_path)
    plain = _row(sequence, "network", checkpoint, tmp_path)
    assert row["odometry"]["ate_m"] == pytest.approx(plain["odometry"]["ate_m"])


@pytest.mark.parametrize(
    ("text", "words"),
    [("align_width", "is not KEY=VALUE"), ("bogus=1", "bogus"), ("align_width=-3", "align_width")],
)
def test_a_bad_variant_is_one_clear_error(text, words):
    with pytest.raises(argparse.ArgumentTypeError, match=words):
        compare.parse_variant(text)
