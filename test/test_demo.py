"""The demo (make demo) end to end, on a small drive and a tiny checkpoint."""

import json

import pytest
from vo_testkit import isolate_ros, make_checkpoint

from sganvo_ros.ros.demo import main

pytestmark = pytest.mark.ros
isolate_ros()


def test_demo_writes_trajectory_metrics_and_pictures(tmp_path, capsys):
    checkpoint = make_checkpoint(tmp_path / "tiny.pt")
    out = tmp_path / "demo_out"
    args = ["--out", str(out), "--checkpoint", str(checkpoint), "--frames", "20"]
    assert main(args + ["--size", "160x48", "--rate", "1"]) == 0
    report = json.loads((out / "metrics.json").read_text())
    assert report["frames"] == 20
    assert report["vo_node"]["processed"] == "20" and report["vo_node"]["dropped"] == "0"
    assert report["odometry"]["evaluated_frames"] == 20 and report["odometry"]["ate_m"] > 0
    assert report["depth"]["images"] == 20
    assert len((out / "trajectory.txt").read_text().splitlines()) == 20
    assert (out / "trajectory.png").stat().st_size > 0
    assert len(list(out.glob("depth_*.png"))) == 4
    printed = capsys.readouterr().out
    assert "20 of 20 frames processed, 0 dropped" in printed and "ATE m" in printed


def test_demo_without_a_model_says_so_in_one_line(tmp_path, capsys):
    missing = tmp_path / "none.pt"
    assert main(["--out", str(tmp_path / "out"), "--checkpoint", str(missing)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: checkpoint {missing} not found; pass -p checkpoint:=FILE.pt"]
