"""``sganvo-play`` fed damaged bags and bad numbers: one error line, exit 2, no traceback."""

from __future__ import annotations

from pathlib import Path

import pytest
from bad_input_testkit import BadInput, assert_refused, cases
from vo_testkit import damaged_bag, isolate_ros, write_texture_bag

from sganvo_ros.ros.play import main

pytestmark = pytest.mark.ros
isolate_ros()


def _good_bag(tmp: Path) -> Path:
    return write_texture_bag(tmp / "drive", 3)


def _with(*extra: str):
    """Argv for a good tiny bag, played fast, with ``extra`` arguments."""
    return lambda tmp: [str(_good_bag(tmp)), "--rate", "100", *extra]


def _bag(build):
    return lambda tmp: [str(build(tmp / "drive")), "--rate", "100"]


def _empty_folder(path: Path) -> Path:
    path.mkdir()
    return path


def _bad_metadata(path: Path) -> Path:
    path.mkdir()
    (path / "metadata.yaml").write_text("rosbag2_bagfile_information: [")
    return path


def _truncated_mcap(path: Path) -> Path:
    bag = write_texture_bag(path, 3)
    file = bag / f"{bag.name}.mcap"
    file.write_bytes(file.read_bytes()[: file.stat().st_size // 2])
    return bag


def _mcap_of_zeros(path: Path) -> Path:
    bag = write_texture_bag(path, 3)
    file = bag / f"{bag.name}.mcap"
    file.write_bytes(bytes(file.stat().st_size))
    return bag


TABLE = [
    BadInput("missing-bag", _bag(lambda path: path), "drive"),
    BadInput("empty-folder", _bag(_empty_folder), "drive"),
    BadInput("bad-metadata", _bag(_bad_metadata), "drive"),
    BadInput("truncated-mcap", _bag(_truncated_mcap), "drive"),
    BadInput("mcap-of-zeros", _bag(_mcap_of_zeros), "drive"),
    BadInput("damaged-mid-way", _bag(damaged_bag), "record"),
    BadInput("unknown-topic", _with("--topics", "/nope"), "/nope"),
    BadInput("rate-nan", _with("--rate", "nan"), "--rate"),
    BadInput("rate-0", _with("--rate", "0"), "--rate"),
    BadInput("rate-negative", _with("--rate", "-2"), "--rate"),
    BadInput("rate-inf", _with("--rate", "inf"), "--rate"),
    BadInput("rate-text", _with("--rate", "fast"), "--rate"),
    BadInput("qos-depth-negative", _with("--qos-depth", "-5"), "--qos-depth"),
    BadInput("qos-depth-0", _with("--qos-depth", "0"), "--qos-depth"),
    BadInput("qos-depth-huge", _with("--qos-depth", str(2**31)), "--qos-depth"),
    BadInput("clock-negative", _with("--clock", "-5"), "--clock"),
    BadInput("clock-nan", _with("--clock", "nan"), "--clock"),
    BadInput("clock-0", _with("--clock", "0"), "--clock"),
    BadInput("wait-nan", _with("--wait-for-subscribers", "nan"), "--wait-for-subscribers"),
    BadInput("wait-negative", _with("--wait-for-subscribers", "-1"), "--wait-for-subscribers"),
]


@cases(TABLE)
def test_play_refuses(case, tmp_path, capsys):
    line = assert_refused(main, case, tmp_path, capsys)
    if case.id == "damaged-mid-way":
        assert "drive" in line and "stopped after" in line
