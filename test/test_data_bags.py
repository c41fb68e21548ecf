"""KITTI folder -> bag -> frames -> training windows, and every kind of bad input."""

import json
import logging
import os
import shutil
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import torch
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from ruamel.yaml import YAML

from sganvo_ros.data import (
    AugmentConfig,
    DataError,
    StereoTopics,
    StereoWindowDataset,
    WindowConfig,
    open_stereo_source,
)
from sganvo_ros.data import ros_messages as msgs
from sganvo_ros.data.kitti import KittiSequence, read_rgb
from sganvo_ros.data.kitti2bag import main as kitti2bag
from sganvo_ros.data.synth import synthesize
from sganvo_ros.geometry import scale_intrinsics
from sganvo_ros.pose_file import read_poses
from sganvo_ros.vo.network_input import InputFit

FRAMES = 12


@pytest.fixture(scope="module")
def kitti(tmp_path_factory):
    root = tmp_path_factory.mktemp("kitti")
    synthesize(root, "00", frames=FRAMES, size=(208, 64), seed=7)
    return root


@pytest.fixture(scope="module")
def bag(kitti, tmp_path_factory):
    out = tmp_path_factory.mktemp("bags") / "drive"
    assert kitti2bag([str(kitti), "--sequence", "00", "--out", str(out)]) == 0
    return out


def test_round_trip_is_bit_exact(kitti, bag):
    sequence = KittiSequence(kitti, "00")
    _, file_poses = read_poses(kitti / "poses/00.txt")
    frames = list(open_stereo_source(bag))
    assert len(frames) == FRAMES
    for i, frame in enumerate(frames):
        name = f"{i:06d}.png"
        np.testing.assert_array_equal(frame.left, read_rgb(sequence.folder / "image_2" / name))
        np.testing.assert_array_equal(frame.right, read_rgb(sequence.folder / "image_3" / name))
        np.testing.assert_array_equal(frame.intrinsics, sequence.calibration.left_intrinsics)
        assert frame.baseline == sequence.calibration.baseline
        assert frame.stamp_ns == i * 100_000_000 and frame.index == i
        # Translations are copied; rotations go through a quaternion, which also makes the
        # file's 7-digit matrices exactly orthonormal.
        np.testing.assert_array_equal(frame.gt_pose[:3, 3], file_poses[i, :3, 3])
        np.testing.assert_allclose(frame.gt_pose[:3, :3], file_poses[i, :3, :3], atol=1e-9)
        np.testing.assert_array_equal(frame.gt_pose[3], [0, 0, 0, 1])

    config = WindowConfig(window=3, stride=1, width=208, height=64)
    windows = list(StereoWindowDataset(bag, config))
    assert len(windows) == FRAMES - 2
    for w, window in enumerate(windows):
        assert window["left"].shape == (3, 3, 64, 208) and window["left"].dtype == torch.float32
        for t in range(3):
            frame = frames[w + t]
            left = (window["left"][t].permute(1, 2, 0) * 255).round().to(torch.uint8).numpy()
            right = (window["right"][t].permute(1, 2, 0) * 255).round().to(torch.uint8).numpy()
            np.testing.assert_array_equal(left, frame.left)
            np.testing.assert_array_equal(right, frame.right)
            np.testing.assert_array_equal(window["gt_pose"][t].numpy(), frame.gt_pose)
            assert window["stamps"][t] == frame.stamp_ns
        assert torch.equal(window["intrinsics"], torch.from_numpy(frames[0].intrinsics).float())
        assert window["baseline"].item() == np.float32(frames[0].baseline)
        assert bool(window["has_gt_pose"])

    stretched = WindowConfig(width=104, height=48, input_fit="stretch")
    small = next(iter(StereoWindowDataset(bag, stretched)))
    expected = scale_intrinsics(torch.from_numpy(frames[0].intrinsics), 104 / 208, 48 / 64)
    assert small["left"].shape == (3, 3, 48, 104)
    assert torch.equal(small["intrinsics"], expected.float())
    # the default fit is the odometer's: the centred 139x64 band of 208x64, then the resize
    small = next(iter(StereoWindowDataset(bag, WindowConfig(width=104, height=48))))
    fit = InputFit.choose((208, 64), (104, 48), "crop")
    assert fit.crop == (34, 0, 139, 64) and small["left"].shape == (3, 3, 48, 104)
    expected = torch.from_numpy(fit.intrinsics(frames[0].intrinsics)).float()
    assert torch.equal(small["intrinsics"], expected)
    pixels = (small["left"][0].permute(1, 2, 0) * 255).round().to(torch.uint8).numpy()
    np.testing.assert_array_equal(pixels, fit.image(frames[0].left))


def test_sqlite3_bag_and_bare_storage_files_read_the_same(kitti, bag, tmp_path):
    out = tmp_path / "lite"
    assert (
        kitti2bag([str(kitti), "--sequence", "00", "--out", str(out), "--storage", "sqlite3"]) == 0
    )
    assert kitti2bag([str(kitti), "--sequence", "00", "--out", str(out)]) == 2  # exists
    [db3] = out.glob("*.db3")
    [mcap] = bag.glob("*.mcap")
    reference = list(open_stereo_source(bag))
    for source in (out, db3, mcap):
        frames = list(open_stereo_source(source))
        assert [f.stamp_ns for f in frames] == [f.stamp_ns for f in reference]
        np.testing.assert_array_equal(frames[-1].left, reference[-1].left)
        np.testing.assert_array_equal(frames[-1].gt_pose, reference[-1].gt_pose)


def test_bag_metadata_is_what_jazzy_plays(bag):
    info = YAML(typ="safe").load((bag / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"
    ]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert all((bag / name).is_file() for name in info["relative_file_paths"])
    assert isinstance(info["custom_data"], dict) and info["custom_data"]
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    defaults = StereoTopics()
    assert set(topics) == set(defaults.to_dict().values())
    assert all(t["message_count"] == FRAMES for t in topics.values())
    assert info["message_count"] == 5 * FRAMES
    for topic in topics.values():
        package, _, name = topic["topic_metadata"]["type"].partition("/msg/")
        description = _jazzy_type_description(package, name)
        if description is None:
            pytest.skip("no Jazzy message packages installed to compare type hashes with")
        jazzy = json.loads(description.read_text())["type_hashes"][0]["hash_string"]
        assert topic["topic_metadata"]["type_description_hash"] == jazzy


def _jazzy_type_description(package: str, name: str) -> Path | None:
    """Find the ``share/<package>/msg/<name>.json`` that an installed Jazzy package ships."""
    prefixes = [Path(sys.prefix)] + [
        Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p
    ]
    for prefix in prefixes:
        path = prefix / "share" / package / "msg" / f"{name}.json"
        if path.is_file():
            return path
    return None


def _write_bag(path: Path, lefts, rights, encoding: str = "rgb8", stamps_right=None) -> None:
    """Write a small stereo bag by hand: images every 0.1 s, CameraInfo once."""
    store = msgs.typestore()
    intrinsics = np.array([[50.0, 0, 16], [0, 50, 8], [0, 0, 1]])
    right_p = np.hstack([intrinsics, [[-25.0], [0], [0]]])
    topics = StereoTopics()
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
        left_p = np.hstack([intrinsics, np.zeros((3, 1))])
        for key, p in (("li", left_p), ("ri", right_p)):
            info = msgs.camera_info_message(intrinsics, p, 32, 16, 0, "cam")
            writer.write(conns[key], 0, store.serialize_cdr(info, msgs.CAMERA_INFO))
        stamps_right = stamps_right or {i: i for i in range(len(rights))}
        events = [(i * 100_000_000, "l", image) for i, image in lefts.items()]
        events += [
            (stamps_right[i] * 100_000_000 + 2_000_000, "r", image) for i, image in rights.items()
        ]
        for stamp, key, image in sorted(events, key=lambda e: (e[0], e[1])):
            message = msgs.image_message(image, stamp, "cam")
            if encoding != "rgb8":
                message.encoding = encoding
                pixels = image[:, :, ::-1] if encoding == "bgr8" else image[:, :, :1]
                message.step = image.shape[1] * pixels.shape[2]
                message.data = np.ascontiguousarray(pixels).reshape(-1)
            writer.write(conns[key], stamp, store.serialize_cdr(message, msgs.IMAGE))


def _random_images(n: int, seed: int = 0, shape=(16, 32, 3)) -> dict[int, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {i: rng.integers(0, 256, shape, dtype=np.uint8) for i in range(n)}


def test_unequal_left_and_right_counts_pair_what_they_can(tmp_path, caplog):
    lefts = _random_images(6)
    rights = {i: img for i, img in _random_images(6, seed=1).items() if i not in (1, 3)}
    _write_bag(tmp_path / "b", lefts, rights, stamps_right={i: i for i in rights})
    with caplog.at_level(logging.WARNING):
        frames = list(open_stereo_source(tmp_path / "b"))
    assert [f.stamp_ns // 100_000_000 for f in frames] == [0, 2, 4, 5]
    np.testing.assert_array_equal(frames[1].right, rights[2])
    np.testing.assert_array_equal(frames[1].left, lefts[2])
    assert frames[0].baseline == 0.5 and frames[0].gt_pose is None
    assert "dropped 2 left and 0 right" in caplog.text


@pytest.mark.parametrize("encoding", ["bgr8", "mono8"])
def test_reads_bgr8_and_mono8(tmp_path, encoding):
    lefts = _random_images(2)
    if encoding == "mono8":
        lefts = {i: np.repeat(img[:, :, :1], 3, axis=2) for i, img in lefts.items()}
    _write_bag(tmp_path / "b", lefts, lefts, encoding=encoding)
    frames = list(open_stereo_source(tmp_path / "b"))
    for frame, image in zip(frames, lefts.values(), strict=True):
        np.testing.assert_array_equal(frame.left, image)


def test_missing_topic_lists_the_topics_the_bag_has(bag):
    topics = StereoTopics(left_image="/stereo/left/image_raw")
    with pytest.raises(DataError) as err:
        open_stereo_source(bag, topics=topics)
    message = str(err.value)
    assert "/stereo/left/image_raw" in message and str(bag) in message
    assert "/kitti/camera_color_left/image_rect (sensor_msgs/msg/Image)" in message


def test_truncated_mcap_names_the_file(bag, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(bag, broken)
    [mcap] = broken.glob("*.mcap")
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    for source in (broken, mcap):
        with pytest.raises(DataError, match="broken"):
            list(open_stereo_source(source))


def test_damaged_mcap_chunks_name_the_file(bag, tmp_path):
    broken = tmp_path / "damaged"
    shutil.copytree(bag, broken)
    [mcap] = broken.glob("*.mcap")
    data = bytearray(mcap.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 100_000] = b"\xff" * 100_000  # record headers with absurd lengths
    mcap.write_bytes(bytes(data))
    with pytest.raises(DataError, match="damaged"):
        list(open_stereo_source(broken))


def test_corrupted_sqlite3_names_the_file(tmp_path):
    bad = tmp_path / "garbage.db3"
    bad.write_bytes(b"this is not a database" * 100)
    with pytest.raises(DataError, match="garbage.db3"):
        list(open_stereo_source(bad))


def test_kitti_folder_without_calib_is_a_clear_error(kitti, tmp_path, capsys):
    copy = tmp_path / "kitti"
    shutil.copytree(kitti, copy)
    (copy / "sequences/00/calib.txt").unlink()
    with pytest.raises(DataError, match="has no calib.txt"):
        open_stereo_source(copy, sequence="00")
    assert kitti2bag([str(copy), "--sequence", "00", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "calib.txt" in err
    assert not (tmp_path / "b").exists()


def test_kitti_folder_with_a_missing_right_image_pairs_the_rest(kitti, tmp_path, caplog):
    copy = tmp_path / "kitti"
    shutil.copytree(kitti, copy)
    (copy / "sequences/00/image_3/000005.png").unlink()
    with caplog.at_level(logging.WARNING):
        frames = list(open_stereo_source(copy, sequence="00"))
    assert [f.index for f in frames] == [i for i in range(FRAMES) if i != 5]
    assert frames[5].stamp_ns == 600_000_000
    assert "dropped 1 left and 0 right" in caplog.text


def test_sequence_without_poses_has_no_ground_truth(kitti, tmp_path):
    copy = tmp_path / "kitti"
    shutil.copytree(kitti, copy)
    (copy / "poses/00.txt").unlink()
    assert kitti2bag([str(copy), "--sequence", "00", "--out", str(tmp_path / "b")]) == 0
    assert all(frame.gt_pose is None for frame in open_stereo_source(tmp_path / "b"))
    window = next(iter(StereoWindowDataset(tmp_path / "b", WindowConfig(width=208, height=64))))
    assert not bool(window["has_gt_pose"])
    assert torch.equal(window["gt_pose"], torch.eye(4, dtype=torch.float64).expand(3, 4, 4))


def test_ranks_get_disjoint_windows_covering_all(bag):
    config = WindowConfig(window=2, stride=3, width=104, height=32)
    everything = [w["index"][0].item() for w in StereoWindowDataset([bag, bag], config)]
    assert len(everything) == 2 * 4  # starts 0, 3, 6, 9 in each bag
    parts = [
        [
            w["index"][0].item()
            for w in StereoWindowDataset([bag, bag], config, rank=r, world_size=3)
        ]
        for r in range(3)
    ]
    assert sorted(sum(parts, [])) == sorted(everything)
    assert [len(p) for p in parts] == [3, 3, 2]


def test_augmented_windows_are_deterministic_for_a_seed(bag):
    augment = AugmentConfig(enabled=True, jitter_probability=1.0, swap_probability=0.5)
    config = WindowConfig(width=104, height=32, augment=augment, shuffle_buffer=4)
    first = list(StereoWindowDataset(bag, config, seed=3))
    again = list(StereoWindowDataset(bag, config, seed=3))
    other = list(StereoWindowDataset(bag, config, seed=4))
    assert all(torch.equal(a["left"], b["left"]) for a, b in zip(first, again, strict=True))
    assert [a["index"].tolist() for a in first] == [b["index"].tolist() for b in again]
    assert not all(torch.equal(a["left"], b["left"]) for a, b in zip(first, other, strict=True))
    loader = torch.utils.data.DataLoader(StereoWindowDataset(bag, config), batch_size=4)
    batch = next(iter(loader))
    assert batch["left"].shape == (4, 3, 3, 32, 104) and batch["gt_pose"].shape == (4, 3, 4, 4)


def test_window_config_round_trips_and_rejects_unknown_keys():
    config = WindowConfig(
        window=5,
        topics=StereoTopics(left_image="/l"),
        augment=AugmentConfig(enabled=True, gamma=(0.9, 1.1)),
    )
    assert WindowConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ValueError, match="unknown AugmentConfig keys: colour_jiter"):
        AugmentConfig.from_dict({"colour_jiter": 1})
    with pytest.raises(ValueError, match="keys: left"):
        StereoTopics.from_dict({"left": "/x"})


def test_streaming_memory_does_not_grow_with_the_bag(tmp_path):
    """600 frames of 2 x 40 KB would be 48 MB held at once; streaming holds a few frames."""
    images = _random_images(8, shape=(64, 208, 3))
    frames = 600
    _write_bag(
        tmp_path / "long",
        {i: images[i % 8] for i in range(frames)},
        {i: images[(i + 1) % 8] for i in range(frames)},
    )
    dataset = StereoWindowDataset(tmp_path / "long", WindowConfig(width=208, height=64))
    tracemalloc.start()
    try:
        count = 0
        for _ in dataset:
            count += 1
            if count == 50:
                early_peak = tracemalloc.get_traced_memory()[1]
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert count == frames - 2
    assert peak < 12e6
    assert peak < early_peak + 2e6
