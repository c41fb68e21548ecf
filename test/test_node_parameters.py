"""vo_node's live parameters: the tunables change a running node, the rest stay read-only."""

import dataclasses
import math

import numpy as np
import pytest
from rclpy.parameter import Parameter
from vo_testkit import (
    INTRINSICS,
    PERIOD_NS,
    START_NS,
    isolate_ros,
    send_and_wait,
    texture_frames,
    tiny_model,
    wait_until,
)

from sganvo_ros.ros.conversion import camera_to_base, extrinsic_matrix, pose_to_matrix
from sganvo_ros.ros.node import main
from sganvo_ros.ros.node_settings import NodeSettings
from sganvo_ros.vo.odometer import Odometer, OdometerConfig

pytestmark = pytest.mark.ros
isolate_ros()
FRAMES = texture_frames(5)
LIVE = {f.name for f in dataclasses.fields(NodeSettings) if f.metadata["live"]}


def set_one(node, name, value):
    [result] = node.set_parameters([Parameter(name, value=value)])
    return result


def offline_base_poses(switch_at: int, config: OdometerConfig) -> np.ndarray:
    """Return FRAMES' base poses: the default config until ``switch_at``, then ``config``."""
    odometer = Odometer(tiny_model(), OdometerConfig())
    t_base_cam = extrinsic_matrix([0.0, 0.0, 0.0], [-0.5, 0.5, -0.5, 0.5])
    poses = []
    for i, (left, right) in enumerate(FRAMES):
        if i == switch_at:
            odometer.reconfigure(config)
        estimate = odometer.step(left, right, INTRINSICS, START_NS + i * PERIOD_NS, 0.54)
        poses.append(camera_to_base(estimate.t_odom_cam, t_base_cam))
    return np.stack(poses)


def test_refine_iterations_set_at_run_time_reach_the_odometer_from_the_next_frame(node_rig):
    node, driver, recorder = node_rig.start()
    send_and_wait(driver, recorder, FRAMES[:2])
    assert set_one(node, "refine_iterations", 0).successful
    assert node.get_parameter("refine_iterations").value == 0
    send_and_wait(driver, recorder, FRAMES[2:], first_index=2)
    poses = np.stack([pose_to_matrix(m.pose.pose) for m in recorder.get("odom")])
    expected = offline_base_poses(2, OdometerConfig(refine_iterations=0))
    np.testing.assert_allclose(poses, expected, atol=1e-9)
    unchanged = offline_base_poses(len(FRAMES), OdometerConfig())
    assert not np.allclose(poses, unchanged, atol=1e-6)  # the change made a difference


def test_publish_depth_set_off_at_run_time_stops_the_depth_output(node_rig):
    node, driver, recorder = node_rig.start()
    send_and_wait(driver, recorder, FRAMES[:2])
    wait_until(lambda: recorder.count("depth") == 2, 30, "the depth of two frames")
    assert set_one(node, "publish_depth", False).successful
    send_and_wait(driver, recorder, FRAMES[2:], first_index=2)
    assert recorder.count("depth") == 2 and recorder.count("odom") == 5


@pytest.mark.parametrize(
    ("name", "value", "took_effect"),
    [
        ("stereo_depth", False, lambda node: node.odometer.stereo_fusion is None),
        ("refine_levels", 2, lambda node: node.odometer.refinement.levels == 2),
        (
            "refine_full_size_iterations",
            5,
            lambda node: node.odometer.refinement.full_size_iterations == 5,
        ),
        ("try_last_motion", False, lambda node: not node.odometer.config.try_last_motion),
        ("refine_on_measured", False, lambda node: not node.odometer.config.refine_on_measured),
        (
            "alignment_directions",
            "forward",
            lambda node: node.odometer.config.alignment_directions == "forward",
        ),
        ("stereo_matcher", "block", lambda node: node.odometer.config.stereo_matcher == "block"),
        (
            "alignment_matcher",
            "semi-global",
            lambda node: node.odometer.config.alignment_matcher == "semi-global",
        ),
        (
            "stereo_subpixel_iterations",
            0,
            lambda node: node.odometer.config.stereo_subpixel_iterations == 0,
        ),
        (
            "stereo_subpixel_slope",
            "never",
            lambda node: node.odometer.config.stereo_subpixel_slope == "never",
        ),
        ("stereo_prior_noise", 0.0, lambda n: n.odometer.config.stereo_prior_noise == 0.0),
        ("ground_floor", False, lambda n: n.odometer.config.ground_floor is False),
        ("ground_floor_texture", 0.0, lambda n: n.odometer.config.ground_floor_texture == 0.0),
        (
            "ground_floor_alignment",
            False,
            lambda n: n.odometer.config.ground_floor_alignment is False,
        ),
        ("keyframe_max_flow_px", 0.0, lambda n: n.odometer.config.keyframe_max_flow_px == 0.0),
        ("refine_depth_noise_px", 0.05, lambda n: n.odometer.config.refine_depth_noise_px == 0.05),
        ("refine_occlusion_px", 0.5, lambda n: n.odometer.config.refine_occlusion_px == 0.5),
        (
            "covariance_gain_reference",
            0.0,
            lambda n: n.odometer.config.covariance_gain_reference == 0.0,
        ),
        ("covariance_gain_window", 7, lambda n: n.odometer.config.covariance_gain_window == 7),
        (
            "covariance_gap_threshold",
            0.0,
            lambda n: n.odometer.config.covariance_gap_threshold == 0.0,
        ),
        ("slow_blur_px", 2.0, lambda n: n.odometer.config.slow_blur_px == 2.0),
        ("step_rotation_stddev", 0.01, lambda n: n.odometer.config.step_rotation_stddev == 0.01),
        (
            "covariance_decorrelation",
            0.2,
            lambda n: n.odometer.config.covariance_decorrelation == 0.2,
        ),
        ("depth_every", 3, lambda node: node.settings.depth_every == 3),
        ("warn_period", 0.5, lambda node: node._status.warn_period_s == 0.5),
        ("pairing_tolerance", 0.02, lambda node: node._pairer.tolerance_ns == 20_000_000),
        ("path_max_length", 7, lambda node: node._path.maxlen == 7),
    ],
)
def test_a_live_parameter_reaches_the_part_that_uses_it(node_rig, name, value, took_effect):
    node, _, _ = node_rig.start()
    result = set_one(node, name, value)
    assert result.successful, result.reason
    assert getattr(node.settings, name) == value and took_effect(node)


def test_the_tunables_are_live_and_the_structure_is_not():
    assert LIVE >= {
        "pairing_tolerance",
        "refine_iterations",
        "refine_levels",
        "refine_finest_level",
        "refine_full_size_iterations",
        "stereo_depth",
        "stereo_matcher",
        "alignment_matcher",
        "stereo_subpixel_iterations",
        "stereo_subpixel_slope",
        "stereo_prior_noise",
        "ground_floor",
        "ground_floor_texture",
        "ground_floor_alignment",
        "try_last_motion",
        "refine_on_measured",
        "alignment_directions",
        "keyframe_max_flow_px",
        "refine_depth_noise_px",
        "refine_occlusion_px",
        "slow_blur_px",
        "path_max_length",
        "publish_depth",
        "depth_every",
        "fallback_intrinsics",
        "fallback_baseline",
        "covariance_scale",
        "covariance_disparity_stddev_px",
        "covariance_decorrelation",
        "covariance_gain_reference",
        "covariance_gain_window",
        "covariance_gap_threshold",
        "step_translation_stddev",
        "step_rotation_stddev",
        "stereo_residual_reference",
        "log_period",
        "warn_period",
    }
    structural = {"checkpoint", "device", "torch_threads", "qos_reliability", "qos_depth"}
    structural |= {"input_fit", "align_width", "network_precision"}
    structural |= {"odom_frame", "base_frame", "camera_frame", "publish_tf", "publish_camera_tf"}
    structural |= {"base_to_camera_translation", "base_to_camera_rotation", "camera_tf_timeout"}
    structural |= {"reset_every", "trajectory_file", "status_period"}
    structural |= {name for name in NodeSettings().to_dict() if name.endswith("_topic")}
    assert not LIVE & structural


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("checkpoint", "other.pt"),
        ("device", "cuda"),
        ("left_image_topic", "/elsewhere"),
        ("qos_reliability", "reliable"),
        ("base_frame", "base_footprint"),
        ("publish_tf", False),
        ("reset_every", 0),
    ],
)
def test_a_structural_parameter_is_read_only(node_rig, name, value):
    node, _, _ = node_rig.start()
    before = node.get_parameter(name).value
    result = set_one(node, name, value)
    assert not result.successful and "read-only" in result.reason
    assert node.get_parameter(name).value == before and getattr(node.settings, name) == before


@pytest.mark.parametrize(
    ("name", "value", "words"),
    [
        ("depth_every", 0, "out of range"),  # the descriptor's IntegerRange
        ("refine_iterations", 5000, "out of range"),
        ("warn_period", -1.0, "out of range"),  # the descriptor's FloatingPointRange
        ("pairing_tolerance", math.inf, "out of range"),
        ("refine_finest_level", 3, "refine_finest_level=3 (below refine_levels)"),
        ("depth_every", 2.5, "parameter depth_every must be a int, got 2.5"),
        ("publish_depth", "yes", "parameter publish_depth must be a bool"),
        ("fallback_baseline", 1e-9, "fallback_baseline=1e-09"),
    ],
)
def test_a_bad_value_is_refused_with_its_reason(node_rig, name, value, words):
    node, _, _ = node_rig.start()
    before = node.settings
    result = set_one(node, name, value)
    assert not result.successful and words in result.reason, result.reason
    assert node.settings == before
    assert node.get_parameter(name).value == getattr(before, name)


def test_ranges_are_declared_in_the_descriptors(node_rig):
    node, _, _ = node_rig.start()
    [depth_every, warn_period, checkpoint] = node.describe_parameters(
        ["depth_every", "warn_period", "checkpoint"]
    )
    assert depth_every.integer_range[0].from_value == 1 and not depth_every.read_only
    assert (warn_period.floating_point_range[0].from_value, warn_period.read_only) == (0.0, False)
    assert checkpoint.read_only and "checkpoint" in checkpoint.description


def test_an_out_of_range_start_value_is_still_one_error_line(checkpoint, capfd):
    args = ["--ros-args", "-p", f"checkpoint:={checkpoint}", "-p", "refine_iterations:=-1"]
    assert main(args) == 2
    lines = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert "invalid vo_node parameter(s): refine_iterations=-1 (in [0, 1000])" in lines[0]
