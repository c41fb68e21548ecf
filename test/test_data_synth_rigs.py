"""Synthetic drives filmed through robots' stereo rigs: calibration, depth and geometry agree."""

import math
from pathlib import Path

import numpy as np
import pytest
from bad_input_testkit import BadInput, assert_refused, cases
from photometric_testkit import stereo_error

from sganvo_ros.data.camera_rig import RIGS, kitti_rig, make_rig
from sganvo_ros.data.drive_list import render_drive
from sganvo_ros.data.errors import DataError
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.synth import main, synthesize

# name: (width, height, fx, fy, baseline m, camera height m), written out, not read from RIGS.
# KITTI's 1241x376 squeezed to 416x128 has pixels 1.6 % wider than tall (fy > fx).
PRESETS = {
    "kitti": (416, 128, 718.856 * 416 / 1241, 718.856 * 128 / 376, 0.54, 1.65),
    "zed": (640, 480, 380.0, 380.0, 0.12, 0.5),
    "realsense_d435": (848, 480, 424.0, 424.0, 0.05, 0.3),
    "oak_d": (640, 400, 440.0, 440.0, 0.075, 0.4),
    "zed_hd720": (1280, 720, 700.0, 700.0, 0.12, 1.0),
}
MAX_PHOTOMETRIC_ERROR = 0.02


def _ground_depth_error(sequence: KittiSequence, camera_height: float) -> float:
    """Relative error of the bottom-centre depth against a flat road ``camera_height`` below.

    A ray ``(v - cy) / fy`` below the optical axis meets the road at z = h fy / (v - cy).
    """
    depth = sequence.depth(0)
    k = sequence.calibration.left_intrinsics
    row = depth.shape[0] - 1
    expected = camera_height * k[1, 1] / (row - k[1, 2])
    return abs(depth[row, depth.shape[1] // 2] / expected - 1.0)


def test_every_preset_is_tested():
    assert set(PRESETS) == set(RIGS)


@pytest.mark.parametrize("name", list(PRESETS))
def test_preset_renders_with_its_calibration_and_height(tmp_path, name):
    width, height, fx, fy, baseline, camera_height = PRESETS[name]
    synthesize(tmp_path, "00", frames=2, seed=1, profile="still", rig=make_rig(name))
    sequence = KittiSequence(tmp_path, "00")
    k = sequence.calibration.left_intrinsics
    assert (k[0, 0], k[1, 1]) == pytest.approx((fx, fy), rel=1e-12)
    assert sequence.calibration.baseline == pytest.approx(baseline, rel=1e-9)
    if name != "kitti":  # KITTI keeps its own principal point
        assert (k[0, 2], k[1, 2]) == ((width - 1) / 2, (height - 1) / 2)
    frame = sequence.frame(0)
    assert frame.left.shape == frame.right.shape == (height, width, 3)
    assert sequence.depth(0).shape == (height, width)
    assert _ground_depth_error(sequence, camera_height) < 0.02
    error = stereo_error(frame.left, frame.right, sequence.depth(0), k, baseline)
    assert error < MAX_PHOTOMETRIC_ERROR


def test_kitti_rig_renders_the_same_bytes_as_the_default(tmp_path):
    synthesize(tmp_path / "default", "00", frames=1, seed=7)
    synthesize(tmp_path / "kitti", "00", frames=1, seed=7, rig=make_rig("kitti"))
    synthesize(tmp_path / "small", "00", frames=1, size=(64, 32), seed=7)
    synthesize(tmp_path / "kitti_small", "00", frames=1, seed=7, rig=make_rig("kitti", (64, 32)))
    for a, b in (("default", "kitti"), ("small", "kitti_small")):
        files = sorted(p.relative_to(tmp_path / a) for p in (tmp_path / a).rglob("*.*"))
        assert len(files) == 6  # three images, calib.txt, times.txt, the poses
        for rel in files:
            assert (tmp_path / a / rel).read_bytes() == (tmp_path / b / rel).read_bytes(), rel


def test_size_scales_the_preset_and_fx_baseline_height_replace_its_own():
    rig = make_rig("zed", size=(320, 240))
    np.testing.assert_array_equal(
        rig.intrinsics, [[190.0, 0.0, 159.75], [0.0, 190.0, 119.75], [0.0, 0.0, 1.0]]
    )
    assert (rig.width, rig.height, rig.baseline, rig.camera_height) == (320, 240, 0.12, 0.5)
    rig = make_rig("zed", size=(320, 240), fx=250.0, baseline=0.3, camera_height=0.9)
    np.testing.assert_array_equal(
        rig.intrinsics, [[250.0, 0.0, 159.75], [0.0, 250.0, 119.75], [0.0, 0.0, 1.0]]
    )
    assert (rig.baseline, rig.camera_height, rig.rate_hz) == (0.3, 0.9, 10.0)
    assert (
        make_rig("kitti", (208, 64)).intrinsics.tobytes()
        == kitti_rig(208, 64).intrinsics.tobytes()
    )


@pytest.mark.parametrize(
    "kwargs, names",
    [
        ({"name": "bogus"}, "kitti, zed, realsense_d435, oak_d, zed_hd720"),
        ({"name": "zed", "fx": 0.0}, "fx"),
        ({"name": "zed", "fx": -380.0}, "fx"),
        ({"name": "zed", "fx": math.inf}, "fx"),
        ({"name": "zed", "baseline": 0.0}, "baseline"),
        ({"name": "zed", "baseline": 2.5}, "baseline"),
        ({"name": "zed", "baseline": math.nan}, "baseline"),
        ({"name": "zed", "camera_height": -0.5}, "camera_height"),
        ({"name": "zed", "camera_height": 6.0}, "camera_height"),
    ],
)
def test_make_rig_refuses_in_one_line_naming_the_option(kwargs, names):
    with pytest.raises(ValueError) as err:
        make_rig(**kwargs)
    assert names in str(err.value) and "\n" not in str(err.value)


def test_a_size_other_than_the_rigs_is_refused(tmp_path):
    with pytest.raises(DataError, match="640x480"):
        synthesize(tmp_path, "00", frames=1, size=(64, 32), rig=make_rig("zed"))
    assert not (tmp_path / "sequences" / "00").exists()


def test_cli_films_through_a_resized_rig_with_its_own_focal_length_baseline_height(tmp_path):
    argv = ["--out", str(tmp_path), "--frames", "1", "--profile", "still", "--rig", "oak_d"]
    extra = ["--size", "320x200", "--fx", "200", "--baseline", "0.2", "--camera-height", "0.8"]
    assert main([*argv, *extra]) == 0
    sequence = KittiSequence(tmp_path, "00")
    k = sequence.calibration.left_intrinsics
    assert (k[0, 0], k[1, 1], k[0, 2], k[1, 2]) == (200.0, 200.0, 159.75, 99.75)
    assert sequence.calibration.baseline == pytest.approx(0.2, rel=1e-9)
    assert sequence.frame(0).left.shape == (200, 320, 3)
    assert _ground_depth_error(sequence, 0.8) < 0.02


def _synth(*args: str):
    return lambda tmp: ["--out", str(tmp / "out"), "--frames", "1", "--rig", "zed", *args]


CLI_CASES = [
    BadInput("rig-unknown", lambda tmp: ["--out", str(tmp / "out"), "--rig", "bogus"], "--rig"),
    BadInput("fx-zero", _synth("--fx", "0"), "--fx"),
    BadInput("fx-nan", _synth("--fx", "nan"), "--fx"),
    BadInput("baseline-negative", _synth("--baseline", "-0.1"), "--baseline"),
    BadInput("baseline-too-wide", _synth("--baseline", "3"), "baseline"),
    BadInput("camera-height-zero", _synth("--camera-height", "0"), "--camera-height"),
    BadInput("camera-height-too-high", _synth("--camera-height", "9"), "camera_height"),
    BadInput("size-too-small", _synth("--size", "4x4"), "--size"),
]


@cases(CLI_CASES)
def test_cli_refuses_bad_rig_options(case, tmp_path, capsys):
    assert_refused(main, case, tmp_path, capsys)


def test_drive_list_entry_films_through_its_rig(tmp_path):
    entry = {"name": "z0", "frames": 1, "seed": 4, "profile": "still", "rig": "zed"}
    folder = render_drive({**entry, "camera_height": 0.7}, tmp_path, Path("unused"))
    sequence = KittiSequence(tmp_path, "z0")
    assert folder == tmp_path / "sequences" / "z0"
    assert sequence.calibration.left_intrinsics[0, 0] == 380.0
    assert sequence.calibration.baseline == pytest.approx(0.12, rel=1e-9)
    assert sequence.frame(0).left.shape == (480, 640, 3)
    assert _ground_depth_error(sequence, 0.7) < 0.02
    with pytest.raises(DataError, match="drive z1: baseline"):
        render_drive({**entry, "name": "z1", "baseline": 5}, tmp_path, Path("unused"))
