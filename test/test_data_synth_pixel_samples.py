"""Pixels that integrate light: several rays a pixel, averaged, against the aliased centre ray."""

from pathlib import Path

import numpy as np
import pytest

from sganvo_ros.data.camera_rig import kitti_rig
from sganvo_ros.data.drive_list import render_drive
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.synth import main, synthesize
from sganvo_ros.data.synth_drive import random_drive
from sganvo_ros.data.synth_sensor import SensorModel
from sganvo_ros.data.synth_world import SynthWorld

WIDTH, HEIGHT = 104, 32


@pytest.fixture(scope="module")
def view():
    drive = random_drive(3, seed=2)
    intrinsics = kitti_rig(WIDTH, HEIGHT).intrinsics
    return SynthWorld.build(drive.path, seed=2), drive.poses[1], intrinsics


def test_samples_average_the_fine_grid_and_keep_the_centre_ray_depth(view):
    world, pose, k = view
    averaged, depth = world.render(pose, k, WIDTH, HEIGHT, pixel_samples=3)
    fine_k = k.copy()
    fine_k[:2] *= 3
    fine_k[:2, 2] += 1.0
    fine, _ = world.render(pose, fine_k, 3 * WIDTH, 3 * HEIGHT)
    np.testing.assert_allclose(
        averaged, fine.reshape(HEIGHT, 3, WIDTH, 3, 3).mean(axis=(1, 3)), atol=1e-6
    )
    _, centre_depth = world.render(pose, k, WIDTH, HEIGHT)
    assert averaged.shape == (HEIGHT, WIDTH, 3) and averaged.dtype == np.float32
    np.testing.assert_array_equal(depth == 0, centre_depth == 0)  # the same sky
    np.testing.assert_allclose(depth, centre_depth, rtol=1e-5)


def test_three_samples_come_three_times_closer_to_the_integrated_pixel(view):
    """A 9x9 average stands for the pixel's integral; the centre ray aliases every edge."""
    world, pose, k = view
    integral, _ = world.render(pose, k, WIDTH, HEIGHT, pixel_samples=9)
    centre, _ = world.render(pose, k, WIDTH, HEIGHT)
    averaged, _ = world.render(pose, k, WIDTH, HEIGHT, pixel_samples=3)
    centre_error = np.abs(centre - integral).mean()
    assert centre_error > 0.01  # edges are there to alias
    assert np.abs(averaged - integral).mean() < 0.5 * centre_error


@pytest.mark.parametrize("samples", [0, 2, -1])
def test_even_or_no_samples_are_refused(view, samples):
    world, pose, k = view
    with pytest.raises(ValueError, match="odd number"):
        world.render(pose, k, WIDTH, HEIGHT, pixel_samples=samples)
    with pytest.raises(ValueError, match="odd number"):
        SensorModel(pixel_samples=samples)


def test_cli_renders_with_samples_and_refuses_an_even_count(tmp_path, capsys):
    args = ["--out", str(tmp_path / "a"), "--frames", "2", "--size", f"{WIDTH}x{HEIGHT}"]
    assert main([*args, "--pixel-samples", "3"]) == 0
    synthesize(tmp_path / "b", "00", frames=2, size=(WIDTH, HEIGHT))
    sampled, plain = (KittiSequence(tmp_path / n, "00").frame(1).left for n in "ab")
    assert sampled.shape == plain.shape and not np.array_equal(sampled, plain)
    capsys.readouterr()
    assert main(["--out", str(tmp_path / "c"), "--frames", "2", "--pixel-samples", "2"]) == 2
    assert capsys.readouterr().err.strip() == (
        "error: pixel_samples must be an odd number >= 1, got 2"
    )


def test_a_drive_list_entry_sets_the_samples(tmp_path):
    entry = {"name": "p0", "frames": 1, "seed": 4, "profile": "still", "rig": "kitti"}
    render_drive({**entry, "pixel_samples": 3}, tmp_path / "a", Path("unused"))
    render_drive(entry, tmp_path / "b", Path("unused"))
    sampled, plain = (KittiSequence(tmp_path / n, "p0") for n in "ab")
    assert not np.array_equal(sampled.frame(0).left, plain.frame(0).left)
    np.testing.assert_allclose(sampled.depth(0), plain.depth(0), atol=1 / 256)
