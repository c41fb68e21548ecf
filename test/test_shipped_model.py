"""The shipped network alone must follow the motion and see depth: turns, speed, Abs Rel.

Runs ``sganvo_ros/models/sganvo_lite.pt`` through the odometer with the refinement and the
stereo fusion off (the paper's method) over its model card's held-out drive ``10`` (seed 110
along the first 300 poses of the real KITTI 10, which turns from the start), and compares
each frame's motion with the truth (``sganvo_ros.evaluate.motion``). The version 1 model,
whose pose output was a constant, scored a yaw correlation of 0 and a forward-speed error
of 37 % on its first 150 frames; version 2.1 scores 0.917 and 19.3 % over the 300 (over the
first 150 alone 0.89 and 21 %: the bars hold for a drive, not for every stretch of it).
Its own depth, scored as ``sganvo-eval run`` scores it, must keep issue 11's Abs Rel < 0.20
(version 2.1: 0.266; version 2.2, whose depth network was fine-tuned alone: 0.193).
Each pair of the drive played backwards must turn the other way
(``sganvo_ros.evaluate.reversal``): version 2.2 read its turns from the scene and failed
that (reversal correlation -0.94), version 2.3 reads the motion. Skipped when ``../shared``
(the real trajectories) is absent. The node's default odometer must keep a still camera
still, and report a covariance that matches its error through a robot rig. The model
fine-tuned through robot cameras (``sganvo_robot.pt``) must see metric depth through one,
where the KITTI-shaped model does not.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from sganvo_ros.checkpoint import shipped_checkpoint
from sganvo_ros.data.camera_rig import make_rig
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.synth import synthesize
from sganvo_ros.evaluate.consistency import CovarianceConsistency
from sganvo_ros.evaluate.depth import DepthEvalConfig, DepthEvaluation, evaluate_depth_map
from sganvo_ros.evaluate.motion import motion_agreement
from sganvo_ros.evaluate.reversal import reversal_agreement
from sganvo_ros.evaluate.trajectory import match_trajectories
from sganvo_ros.vo import odometer as odometer_module
from sganvo_ros.vo.network_input import cropped
from sganvo_ros.vo.odometer import Odometer, OdometerConfig

KITTI_10 = Path(__file__).resolve().parents[2] / "shared/data/kitti_odometry_gt_poses/10.txt"
FRAMES = 300  # the model card's drive 10
MIN_YAW_CORRELATION = 0.9  # the bar of the issue that shipped it
MAX_SPEED_ERROR_PERCENT = 20.0
MAX_DEPTH_ABS_REL = 0.20
# A network that reads the motion scores about 1 on both (sganvo_ros.evaluate.reversal);
# these leave room for one that blends in a prior. Version 2.2: -0.94 and 0.37 over the drive.
MIN_REVERSAL_CORRELATION = 0.5
MIN_MOTION_PART_CORRELATION = 0.8
NETWORK_ALONE = OdometerConfig(refine_iterations=0, stereo_depth=False)


@pytest.fixture(scope="module")
def drive_10(tmp_path_factory) -> KittiSequence:
    if not KITTI_10.is_file():
        pytest.skip("../shared is absent")
    root = tmp_path_factory.mktemp("drive_10")
    synthesize(root, "00", FRAMES, (416, 128), seed=110, trajectory=KITTI_10)
    return KittiSequence(root, "00")


def _network_alone(model: str, sequence: KittiSequence) -> tuple[dict, dict]:
    """Score the shipped ``model``'s network alone over ``sequence``: motion, depth."""
    odometer = Odometer.from_checkpoint(shipped_checkpoint(model), config=NETWORK_ALONE)
    depth = DepthEvaluation(DepthEvalConfig())
    poses = []
    for position, frame in enumerate(sequence.frames()):
        estimate = odometer.step(
            frame.left, None, frame.intrinsics, frame.stamp_ns, frame.baseline
        )
        poses.append(estimate.t_odom_cam)
        truth = cropped(sequence.depth(position), estimate.input_crop)
        depth.images.append(evaluate_depth_map(truth, estimate.network_depth, depth.config))
    frames = np.arange(len(poses))
    matched = match_trajectories(frames, sequence.poses, frames, np.stack(poses))
    assert len(depth.images) == len(sequence.poses)
    return motion_agreement(matched).to_dict(), depth.metrics()


def test_the_shipped_network_alone_follows_the_motion(drive_10) -> None:
    motion, depth = _network_alone("lite", drive_10)
    assert motion["yaw_correlation"] > MIN_YAW_CORRELATION, motion
    assert motion["yaw_amplitude"] > 0.5, motion
    assert motion["speed_error_percent"] < MAX_SPEED_ERROR_PERCENT, motion
    assert depth["abs_rel"] < MAX_DEPTH_ABS_REL, depth


def test_the_shipped_network_reads_the_motion_not_the_scene(drive_10) -> None:
    """Played backwards, a pair must turn the other way (version 2.2 turned the same way)."""
    odometer = Odometer.from_checkpoint(shipped_checkpoint(), config=NETWORK_ALONE)
    frames = list(drive_10.frames())
    figures = reversal_agreement(odometer, frames, drive_10.poses, every=3).to_dict()
    assert figures["pairs"] == 100
    assert figures["reversal_correlation"] > MIN_REVERSAL_CORRELATION, figures
    assert figures["motion_yaw_correlation"] > MIN_MOTION_PART_CORRELATION, figures


def _first_step_backwards(odometer: Odometer, sequence: KittiSequence, later: int) -> float:
    """Return the error (m) of the step from frame ``later`` back to ``later - 1``, fresh."""
    odometer.reset()
    step = []
    images = (sequence.frame(later), sequence.frame(later - 1))
    stamps = (images[1].stamp_ns, images[0].stamp_ns)
    for frame, stamp_ns in zip(images, stamps, strict=True):
        estimate = odometer.step(
            frame.left, frame.right, frame.intrinsics, stamp_ns, frame.baseline
        )
        step.append(estimate.t_odom_cam)
    estimated = np.linalg.inv(step[0]) @ step[1]
    truth = np.linalg.inv(sequence.poses[later]) @ sequence.poses[later - 1]
    return float(np.linalg.norm((np.linalg.inv(truth) @ estimated)[:3, 3]))


def test_a_camera_that_reverses_from_the_start_is_followed(drive_10, monkeypatch) -> None:
    """A network that says "forward" to a reversing camera must not lead the first step.

    Version 2.2 did, from the scene; version 2.3 reads the motion, so the wrong guess is
    made here by playing the network's own guess backwards.
    """
    odometer = Odometer.from_checkpoint(shipped_checkpoint())
    starts = range(2, FRAMES, 15)  # 20 first steps backwards, each from a fresh odometer
    errors = [_first_step_backwards(odometer, drive_10, later) for later in starts]
    assert max(errors) < 0.05, errors
    generate = odometer.model.generate  # the part of a network step that gives the motion

    def the_wrong_way(*args, **kwargs):
        out = generate(*args, **kwargs)
        return replace(out, t_prev_cur=torch.linalg.inv(out.t_prev_cur))

    monkeypatch.setattr(odometer.model, "generate", the_wrong_way)
    misled = [_first_step_backwards(odometer, drive_10, later) for later in starts]
    assert max(misled) < 0.05, misled
    monkeypatch.setattr(odometer_module, "_starts_without_a_last_motion", lambda start: [])
    alone = [_first_step_backwards(odometer, drive_10, later) for later in starts]
    assert max(alone) > 0.5, alone  # from the wrong guess alone some go astray


@pytest.mark.parametrize("rig", ["kitti", "zed"])
def test_a_still_camera_stays_still_in_the_default_odometer(tmp_path, rig) -> None:
    """A robot that waits: the node's default odometer must not drift (issue bar: 5 cm)."""
    size = (416, 128) if rig == "kitti" else (320, 240)  # a half-size ZED renders fast
    synthesize(tmp_path, "00", 40, seed=77, profile="still", rig=make_rig(rig, size=size))
    sequence = KittiSequence(tmp_path, "00")
    odometer = Odometer.from_checkpoint(shipped_checkpoint())
    for frame in sequence.frames():
        estimate = odometer.step(
            frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
        )
    drift = float(np.linalg.norm(estimate.t_odom_cam[:3, 3]))
    assert estimate.index == 39 and drift < 0.05, drift


@pytest.fixture(scope="module")
def zed_drive(tmp_path_factory) -> KittiSequence:
    """50 frames through a ZED-like rig at speed (a narrow pair: block matches aligned under)."""
    root = tmp_path_factory.mktemp("zed")
    synthesize(root, "00", 50, seed=5220, profile="random", rig=make_rig("zed"))
    return KittiSequence(root, "00")


def _steps(odometer: Odometer, drive: KittiSequence) -> list[tuple[object, np.ndarray]]:
    """Each tracked frame's estimate with its true step."""
    steps, previous = [], None
    for frame in drive.frames():
        estimate = odometer.step(
            frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
        )
        if previous is not None:
            steps.append((estimate, np.linalg.inv(previous) @ frame.gt_pose))
        previous = frame.gt_pose
    return steps


def _step_consistency(drive: KittiSequence, config: OdometerConfig | None = None) -> dict:
    """Score the default odometer's step covariance against its error over ``drive``."""
    consistency = CovarianceConsistency.empty()
    odometer = Odometer.from_checkpoint(shipped_checkpoint(), config=config)
    gains, gaps = [], 0
    for estimate, truth in _steps(odometer, drive):
        if estimate.covariance_source == "alignment":
            consistency.add(estimate.t_prev_cur, truth, estimate.step_covariance)
            gaps += estimate.gap_covariance is not None
        gains.append(estimate.covariance_gain)
    return consistency.to_dict() | {"last_gain": gains[-1], "gaps": gaps}


def test_the_covariance_through_a_robot_rig_matches_the_error(zed_drive) -> None:
    """A ZED-like rig at speed, through the node's default odometer: NEES near 1.

    Block matching on a narrow pair gets its own calibrated noise, and a disparity offset
    carries the step's length. With one noise fitted on KITTI's block matching (four
    versions ago) this drive scored a mean NEES of 0.31 and a rotation part of 0.10: a yaw
    ten times too uncertain for a filter. The noise is fitted through pixels that integrate
    the light (3x3 rays a pixel), and this drive renders one ray a pixel, whose aliased
    edges make block matches err more. The covariance gain learns that from the two
    alignment directions' disagreement, and the frames whose directions disagree beyond
    chi-square's 99 % point take in their gap: this drive scores 1.61 with both, 2.07 with
    the gain alone, 2.23 with the gap alone and 2.97 with neither.
    """
    result = _step_consistency(zed_drive)
    assert result["frames"] >= 45, result["frames"]
    assert 0.5 < result["full"]["mean_nees"] < 2.5, result
    assert result["rotation"]["mean_nees"] > 0.3, result


def test_the_covariance_gain_learns_that_a_one_ray_cameras_matches_err_more(zed_drive) -> None:
    """The same drive without the gain: a covariance too sure, and a gain of 1 throughout.

    The two directions disagree by a median of 1.84 on this drive (0.918 on the 3x3-ray
    calibration drives), so the gain ends at 2.01 and the mean NEES falls from 2.23 to 1.61.
    """
    without = _step_consistency(zed_drive, OdometerConfig(covariance_gain_reference=0.0))
    with_gain = _step_consistency(zed_drive)
    assert without["last_gain"] == 1.0 and with_gain["last_gain"] > 1.3, with_gain
    assert with_gain["full"]["mean_nees"] < 0.85 * without["full"]["mean_nees"], (
        with_gain, without
    )  # fmt: skip


def test_the_frames_whose_directions_disagree_take_in_their_gap(zed_drive) -> None:
    """The same drive without the gap: its heavy tail of frames too sure.

    14 of its 49 steps disagree beyond the 99 % point, and their gaps take the mean NEES from
    2.07 to 1.61. Without the gap's dependence on each frame's own two directions this
    would not fall.
    """
    without = _step_consistency(zed_drive, OdometerConfig(covariance_gap_threshold=0.0))
    with_gap = _step_consistency(zed_drive)
    assert without["gaps"] == 0 and 5 <= with_gap["gaps"] <= 30, with_gap
    assert with_gap["full"]["mean_nees"] < 0.9 * without["full"]["mean_nees"], (
        with_gap, without
    )  # fmt: skip


def test_a_creeping_cameras_step_carries_both_alignments_against_the_keyframe(
    tmp_path, monkeypatch
) -> None:
    """KITTI's rig waits, then creeps off: the keyframe carries most frames.

    Each such step is the difference of two frames' alignments against the keyframe, so its
    covariance carries both. Counting the previous frame's pose as known made the steps too
    sure: on this drive a mean NEES of 2.16, against 1.64 with both.
    """
    synthesize(tmp_path, "00", 80, (416, 128), seed=5300, profile="slow_start")
    drive = KittiSequence(tmp_path, "00")
    both = _step_consistency(drive)["full"]["mean_nees"]
    step_from_keyframe = odometer_module.step_from_keyframe
    monkeypatch.setattr(
        odometer_module,
        "step_from_keyframe",
        lambda current, t_key_cur, previous, t_key_prev: step_from_keyframe(
            current, t_key_cur, None, t_key_prev
        ),
    )
    previous_known = _step_consistency(drive)["full"]["mean_nees"]
    assert 0.5 < both < 2.0, both
    assert both < 0.85 * previous_known, (both, previous_known)


def test_aligning_both_ways_lowers_the_step_error_through_a_narrow_pair(zed_drive) -> None:
    """The default aligns both ways on a narrow pair: each step under two frames' depths.

    Their noises are independent, so the mean of the two alignments errs less than the
    forward one alone (on this drive 7.7 against 11.7 mm a step).
    """

    def mean_error(config: OdometerConfig) -> float:
        odometer = Odometer.from_checkpoint(shipped_checkpoint(), config=config)
        errors = [
            np.linalg.norm(estimate.t_prev_cur[:3, 3] - truth[:3, 3])
            for estimate, truth in _steps(odometer, zed_drive)
        ]
        return float(np.mean(errors))

    both, forward = mean_error(OdometerConfig()), mean_error(
        OdometerConfig(alignment_directions="forward")
    )
    assert both < 0.95 * forward, (both, forward)


def test_the_covariance_through_a_camera_narrower_than_the_network_matches_the_error(
    tmp_path, monkeypatch
) -> None:
    """A 320x240 ZED is enlarged to the network's 416 px before matching: NEES near 1.

    Its interpolated pixels hold no more than the camera's, so the disparity noise in the
    view's pixels grows as the enlargement squared (``disparity_noise_gain``). Without
    that the covariance was too small: on this drive a mean NEES of 4.1, where the full-size
    ZED on the same path scores 1.5; with it, 1.8.
    """
    synthesize(tmp_path, "00", 50, seed=5221, profile="random", rig=make_rig("zed", (320, 240)))
    drive = KittiSequence(tmp_path, "00")

    def mean_nees() -> float:
        result = _step_consistency(drive)
        assert result["frames"] >= 45, result["frames"]
        return result["full"]["mean_nees"]

    with_gain = mean_nees()
    monkeypatch.setattr(odometer_module, "disparity_noise_gain", lambda enlargement: 1.0)
    without_gain = mean_nees()
    assert 0.5 < with_gain < 2.0, with_gain
    assert without_gain > 2.5, without_gain


def _depth_abs_rel(drive: KittiSequence, config: OdometerConfig) -> float:
    """Return the shipped odometer's depth Abs Rel over ``drive``, scored as the eval CLI does."""
    odometer = Odometer.from_checkpoint(shipped_checkpoint(), config=config)
    depth = DepthEvaluation(DepthEvalConfig())
    for position, frame in enumerate(drive.frames()):
        estimate = odometer.step(
            frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
        )
        truth = cropped(drive.depth(position), estimate.input_crop)
        depth.images.append(evaluate_depth_map(truth, estimate.depth, depth.config))
    return depth.metrics()["abs_rel"]


def test_the_depth_through_a_narrow_pair_leans_on_the_network_where_matches_are_weak(
    tmp_path,
) -> None:
    """An OAK-D-like pair: far points have a pixel or two of disparity, and heavy-tailed errors.

    Averaging each match with the network scaled by the matches nearby, by their inverse
    variances (``stereo_prior_noise``), must lower the depth's Abs Rel against the matches as
    measured: on this drive 0.199 against 0.210, since the disparity slope on a narrow pair
    (``stereo_subpixel_slope: auto``) made the matches better (0.207 against 0.248 before).
    """
    synthesize(tmp_path, "00", 20, seed=5230, profile="random", rig=make_rig("oak_d"))
    drive = KittiSequence(tmp_path, "00")

    # without the ground floor, which holds many of the same pixels (the test below)
    averaged = _depth_abs_rel(drive, OdometerConfig(ground_floor=False))
    as_measured = _depth_abs_rel(drive, OdometerConfig(stereo_prior_noise=0.0, ground_floor=False))
    assert averaged < 0.97 * as_measured, (averaged, as_measured)


def test_the_depth_through_a_narrow_low_pair_is_held_before_the_ground(tmp_path) -> None:
    """A D435-like pair 0.3 m over the road: its textureless asphalt barely matches.

    The ground floor (``vo/ground_floor.py``) must bring the depth image under issue 15's
    Abs Rel of 0.2, and well under the depth without it (on these 12 frames 0.114 against 0.266).
    """
    synthesize(tmp_path, "00", 12, seed=5231, profile="random", rig=make_rig("realsense_d435"))
    drive = KittiSequence(tmp_path, "00")

    floored = _depth_abs_rel(drive, OdometerConfig())
    unfloored = _depth_abs_rel(drive, OdometerConfig(ground_floor=False))
    assert floored < 0.2 and floored < 0.75 * unfloored, (floored, unfloored)


def test_the_robot_model_alone_sees_metric_depth_through_a_robot_rig(zed_drive) -> None:
    """``sganvo_robot.pt``, the network alone, through the ZED-like drive (no training seed).

    Through this camera, 0.5 m above the road, the KITTI-shaped model's depth is short by a
    factor of about two: on these 50 frames δ < 1.25 of 0.001, Abs Rel 0.472, and its speed
    29.7 % off. The robot model, fine-tuned through such cameras, scores 0.357, 0.361 and
    19.4 %. The bars sit between the two (the path barely turns, so yaw is not scored here;
    ``bench/network_health.py --rig zed`` scores it along KITTI 10's turns).
    """
    motion, depth = _network_alone("robot", zed_drive)
    assert depth["a1"] > 0.25, depth
    assert depth["abs_rel"] < 0.42, depth
    assert motion["speed_error_percent"] < 25.0, motion
