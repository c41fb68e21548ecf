"""Training windows never hold the geometry ``sganvo-eval run`` refuses (issue 12, item 4).

A right image of another size than its left one would be stretched to the network size, and a
window across a stamp that goes backwards would teach a motion that never happened. Such frames
are skipped or start a new run of windows, with a counted warning.
"""

import logging
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin

from sganvo_ros.data import StereoTopics, StereoWindowDataset, WindowConfig
from sganvo_ros.data import ros_messages as msgs
from sganvo_ros.data.counted_warning import CountedWarning

INTRINSICS = np.array([[50.0, 0.0, 16.0], [0.0, 50.0, 8.0], [0.0, 0.0, 1.0]])
PERIOD_NS = 100_000_000
SIZE = (16, 32, 3)  # height, width, channels


def _write_bag(
    path: Path,
    stamps: list[float],
    right_shapes: dict[int, tuple] | None = None,
    left_intrinsics: dict[int, np.ndarray] | None = None,
) -> None:
    """Write a stereo bag: frame ``i`` at header stamp ``stamps[i]`` periods, logged in order.

    ``right_shapes`` gives some frames a right image of another shape; ``left_intrinsics``
    sends a new left CameraInfo just before some frames.
    """
    store = msgs.typestore()
    topics = StereoTopics()
    rng = np.random.default_rng(0)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {
            name: writer.add_connection(topic, msgtype, typestore=store)
            for name, topic, msgtype in (
                ("li", topics.left_info, msgs.CAMERA_INFO),
                ("ri", topics.right_info, msgs.CAMERA_INFO),
                ("l", topics.left_image, msgs.IMAGE),
                ("r", topics.right_image, msgs.IMAGE),
            )
        }
        left_p = np.hstack([INTRINSICS, np.zeros((3, 1))])
        right_p = np.hstack([INTRINSICS, [[-25.0], [0.0], [0.0]]])
        for key, projection in (("li", left_p), ("ri", right_p)):
            info = msgs.camera_info_message(INTRINSICS, projection, 32, 16, 0, "cam")
            writer.write(conns[key], 0, store.serialize_cdr(info, msgs.CAMERA_INFO))
        for i, stamp in enumerate(stamps):
            header_ns = int(stamp * PERIOD_NS)
            if i in (left_intrinsics or {}):
                k = left_intrinsics[i]
                info = msgs.camera_info_message(k, np.hstack([k, np.zeros((3, 1))]), 32, 16, 0, "")
                logged_ns = (i + 1) * PERIOD_NS - 1
                writer.write(conns["li"], logged_ns, store.serialize_cdr(info, msgs.CAMERA_INFO))
            shapes = {"l": SIZE, "r": (right_shapes or {}).get(i, SIZE)}
            for key, shape in shapes.items():
                image = rng.integers(0, 256, shape, dtype=np.uint8)
                message = msgs.image_message(image, header_ns, "cam")
                logged_ns = (i + 1) * PERIOD_NS + (key == "r")
                writer.write(conns[key], logged_ns, store.serialize_cdr(message, msgs.IMAGE))


def _windows(bag: Path, window: int) -> list[list[int]]:
    config = WindowConfig(window=window, width=32, height=16)
    return [sample["index"].tolist() for sample in StereoWindowDataset(bag, config)]


def test_a_right_image_of_another_size_is_skipped_with_a_counted_warning(tmp_path, caplog):
    _write_bag(tmp_path / "bag", [0, 1, 2, 3, 4, 5], right_shapes={2: (8, 16, 3)})
    with caplog.at_level(logging.WARNING):
        windows = _windows(tmp_path / "bag", window=2)
    assert windows == [[0, 1], [3, 4], [4, 5]]  # no window holds frame 2, none spans it
    assert "skipped frame 2" in caplog.text and "32x16" in caplog.text
    assert "16x8" in caplog.text and "(1 so far)" in caplog.text


def test_frames_with_unusable_intrinsics_are_skipped(tmp_path, caplog):
    broken = INTRINSICS.copy()
    broken[0, 0] = np.nan
    _write_bag(tmp_path / "bag", [0, 1, 2, 3, 4, 5], left_intrinsics={2: broken, 4: INTRINSICS})
    with caplog.at_level(logging.WARNING):
        windows = _windows(tmp_path / "bag", window=2)
    assert windows == [[0, 1], [4, 5]]
    assert "skipped frame 2" in caplog.text and "intrinsics are not finite" in caplog.text
    assert "skipped frame 3" not in caplog.text  # counted, but only the first is logged


def test_a_stamp_that_goes_backwards_starts_a_new_run_of_windows(tmp_path, caplog):
    _write_bag(tmp_path / "bag", [0, 1, 2, 3, 1.5, 2.5, 3.5])
    with caplog.at_level(logging.WARNING):
        windows = _windows(tmp_path / "bag", window=3)
    assert windows == [[0, 1, 2], [1, 2, 3], [4, 5, 6]]
    assert "frame 4 at 150000000 ns does not follow the previous frame at 300000000 ns" in (
        caplog.text
    )


def test_a_repeated_stamp_starts_a_new_run_too(tmp_path):
    _write_bag(tmp_path / "bag", [0, 1, 1, 2, 3])
    assert _windows(tmp_path / "bag", window=2) == [[0, 1], [2, 3], [3, 4]]


def test_counted_warning_logs_the_first_and_every_nth_with_the_count(caplog):
    warn = CountedWarning(logging.getLogger("test"), every=100)
    with caplog.at_level(logging.WARNING):
        for _ in range(250):
            warn("bad frame")
    assert warn.count == 250
    assert [r.getMessage() for r in caplog.records] == [
        "bad frame (1 so far)",
        "bad frame (100 so far)",
        "bad frame (200 so far)",
    ]
