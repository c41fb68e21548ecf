"""``bench/node_latency.py`` says where the frames that gave no odometry went."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import node_latency  # noqa: E402


def test_frames_that_never_arrived_are_the_transports_and_the_rest_are_named():
    before = {"received_left": 20, "received_right": 20, "dropped_busy": 1, "processed": 19}
    after = {
        "received_left": 118,
        "received_right": 116,
        "dropped_busy": 4,
        "dropped_unpaired": 2,
        "bad_size": 0,
        "processed": 110,
    }
    assert node_latency.losses(100, before, after) == {
        "transport": 4,  # 96 right images of 100 arrived
        "dropped_busy": 3,
        "dropped_unpaired": 2,
    }


def test_nothing_lost_is_an_empty_transport_count():
    counts = {"received_left": 50, "received_right": 50, "dropped_busy": 0}
    after = {"received_left": 150, "received_right": 150, "dropped_busy": 0}
    assert node_latency.losses(100, counts, after) == {"transport": 0}


def test_a_node_parameter_is_set_by_name_with_its_value_read_as_yaml():
    assert node_latency._parameter("torch_threads=2") == ("torch_threads", 2)
    assert node_latency._parameter("qos_reliability=reliable") == ("qos_reliability", "reliable")
    assert node_latency._parameter("publish_depth=false") == ("publish_depth", False)


def test_a_parameter_without_a_value_is_a_one_line_error():
    with pytest.raises(SystemExit, match="NAME=VALUE"):
        node_latency._parameter("torch_threads")


def test_the_odometer_alone_takes_the_set_values_that_are_odometer_settings():
    config = node_latency.odometer_config({"network_precision": "bfloat16", "torch_threads": 2})
    assert config.network_precision == "bfloat16"
    assert node_latency.odometer_config({}) == node_latency.OdometerConfig()
