"""vo_node's input topics are relative by default: a namespace or a remap moves them."""

import pytest
import torch
from rclpy.parameter import Parameter
from vo_testkit import Spinner, isolate_ros

from sganvo_ros.ros.node import VoNode

pytestmark = pytest.mark.ros
isolate_ros()
INPUTS = ("left/image_rect", "right/image_rect", "left/camera_info", "right/camera_info")


@pytest.fixture
def spinner():
    spinner = Spinner()
    threads = torch.get_num_threads()
    yield spinner
    spinner.close()
    torch.set_num_threads(threads)


def inputs(node) -> set[str]:
    """Return the resolved names the node subscribes to (its own, not the DDS graph)."""
    return {subscription.topic_name for subscription in node.subscriptions}


def test_a_namespace_moves_the_default_inputs(spinner, checkpoint):
    node = spinner.add(
        VoNode(
            context=spinner.context,
            namespace="robot",
            parameter_overrides=[Parameter("checkpoint", value=str(checkpoint))],
        )
    )
    assert inputs(node) >= {f"/robot/{topic}" for topic in INPUTS}
    assert not inputs(node) & {f"/{topic}" for topic in INPUTS}


def test_a_remap_moves_an_input(spinner, checkpoint):
    node = spinner.add(
        VoNode(
            context=spinner.context,
            cli_args=["--ros-args", "-r", "left/image_rect:=/stereo/left/image_rect_color"],
            parameter_overrides=[Parameter("checkpoint", value=str(checkpoint))],
        )
    )
    assert "/stereo/left/image_rect_color" in inputs(node)
    assert "/left/image_rect" not in inputs(node)
    assert {"/right/image_rect", "/left/camera_info", "/right/camera_info"} <= inputs(node)
