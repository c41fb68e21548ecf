"""sganvo-play: raw CDR out, recorded timing, /clock, --loop, errors."""

import os
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

import pytest
import rclpy
from rclpy.qos import QoSProfile
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image
from vo_testkit import (
    PERIOD_NS,
    START_NS,
    Spinner,
    damaged_bag,
    isolate_ros,
    wait_until,
    write_texture_bag,
)

from sganvo_ros.data.topics import StereoTopics
from sganvo_ros.ros.play import Player, main, message_class

pytestmark = pytest.mark.ros
isolate_ros()
FRAMES = 10


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    return write_texture_bag(tmp_path_factory.mktemp("bag") / "texture", FRAMES)


def _bag_messages(bag):
    with Reader(bag) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        raw = {topic: [] for topic in types}
        for connection, _, data in reader.messages():
            raw[connection.topic].append(bytes(data))
    return types, raw


@pytest.fixture
def listener():
    spinner = Spinner()
    node = spinner.add(rclpy.create_node("listener", context=spinner.context))
    yield spinner, node
    spinner.close()


def test_replays_every_message_unchanged_with_the_recorded_timing(bag, listener, caplog):
    spinner, node = listener
    types, expected = _bag_messages(bag)
    received = {topic: [] for topic in types}
    for topic, msgtype in types.items():
        node.create_subscription(
            message_class(msgtype, topic),
            topic,
            received[topic].append,
            QoSProfile(depth=100),
            raw=True,
        )
    clock = []
    node.create_subscription(Clock, "/clock", clock.append, QoSProfile(depth=1000))

    start = time.monotonic()
    rate = 4.0
    assert main([str(bag), "--rate", str(rate), "--clock", "--wait-for-subscribers", "20"]) == 0
    elapsed = time.monotonic() - start
    assert "not acknowledged" not in caplog.text  # it exits once the listener has them all
    wait_until(
        lambda: all(len(received[t]) == FRAMES for t in types), 20, "every replayed message"
    )
    assert len(types) == 5
    for topic in types:
        assert received[topic] == expected[topic], topic  # byte for byte: stamps included
    assert elapsed >= (FRAMES - 1) * PERIOD_NS * 1e-9 / rate  # it waits out the recording

    stamps = [c.clock.sec * 1_000_000_000 + c.clock.nanosec for c in clock]
    assert len(stamps) >= FRAMES
    assert stamps == sorted(stamps)
    assert START_NS <= stamps[0] and stamps[-1] == START_NS + (FRAMES - 1) * PERIOD_NS


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM])
def test_loop_replays_until_interrupted(bag, listener, stop):
    spinner, node = listener
    topic = StereoTopics().left_image
    images = []
    node.create_subscription(Image, topic, images.append, QoSProfile(depth=100))
    process = subprocess.Popen(
        [sys.executable, "-m", "sganvo_ros.ros.play", str(bag), "--loop", "--rate", "10"]
        + ["--topics", topic, "--wait-for-subscribers", "20"],
        env=os.environ.copy(),
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_until(lambda: len(images) > 2 * FRAMES, 30, "a second loop of the bag")
    finally:
        process.send_signal(stop)
        _, err = process.communicate(timeout=20)
    assert process.returncode == 0, err
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in images]
    assert stamps[FRAMES] == stamps[0]  # the bag starts over, stamps as recorded


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["{missing}"], "no such bag"),
        (["{bag}", "--topics", "/nope"], "no topic(s) /nope in the bag"),
        (["{not_a_bag}"], "not a readable rosbag2"),
    ],
)
def test_bad_input_is_one_error_line(bag, tmp_path, capsys, args, words):
    (tmp_path / "not_a_bag").mkdir()
    paths = {"bag": bag, "missing": tmp_path / "missing", "not_a_bag": tmp_path / "not_a_bag"}
    assert main([a.format(**paths) for a in args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and words in err[0]


def test_a_bag_damaged_mid_way_stops_with_an_error_after_delivering_what_came_before(
    tmp_path, listener, capsys
):
    spinner, node = listener
    bag = damaged_bag(tmp_path / "damaged")
    topic = StereoTopics().left_image
    images = []
    node.create_subscription(Image, topic, images.append, QoSProfile(depth=100))
    argv = [str(bag), "--rate", "50", "--topics", topic, "--wait-for-subscribers", "20"]
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {bag}: record ")
    readable = int(err[0].split("record ")[1].split()[0])
    assert 0 < readable < 25  # the first chunk played, the second is damaged
    wait_until(lambda: len(images) == readable, 20, "the images before the damage")


def test_a_very_slow_rate_waits_in_slices_not_one_overflowing_sleep(bag, listener):
    """``--rate 1e-12`` puts the next message 3 000 years away: beyond ``time.sleep``."""
    spinner, node = listener
    player = Player(node, bag, rate=1e-12)
    checks = iter([True, True, False])
    player.node = SimpleNamespace(context=SimpleNamespace(ok=lambda: next(checks)))
    start = time.monotonic()
    player._wait_until(start + PERIOD_NS * 1e-9 / player.rate, 0)  # returns on shutdown
    assert time.monotonic() - start < 1.0
