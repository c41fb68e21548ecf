"""The ground fitted to the matches, and the floor it sets under the depth image."""

import numpy as np
import pytest

from sganvo_ros.vo.ground_floor import GroundFloor, GroundPlane, fit_ground_plane, texture

HEIGHT, WIDTH = 128, 416
K = np.array([[208.0, 0.0, 208.0], [0.0, 208.0, 64.0], [0.0, 0.0, 1.0]])
FX_BASELINE = 208.0 * 0.05  # a D435-like pair at the network's size, px m


def ground_disparity(camera_height_m: float, roll: float = 0.0) -> np.ndarray:
    """Return the disparity of flat ground under a level camera: ``fx b (v - cy) / (h fy)``."""
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)
    rows_below = (v - K[1, 2]) + roll * (u - K[0, 2])
    disparity = FX_BASELINE * rows_below / (camera_height_m * K[1, 1])
    return np.where(disparity > 0.25, disparity, np.nan).astype(np.float32)


def test_the_plane_of_noisy_ground_matches_gives_the_camera_height() -> None:
    rng = np.random.default_rng(3)
    matches = ground_disparity(0.3) + rng.normal(0.0, 0.1, (HEIGHT, WIDTH)).astype(np.float32)
    matches[rng.random(matches.shape) < 0.5] = np.nan  # half unmatched
    plane = fit_ground_plane(matches, K, FX_BASELINE)
    assert plane is not None
    assert plane.height_m(K, FX_BASELINE) == pytest.approx(0.3, rel=0.01)
    assert abs(plane.a) < 1e-3 and plane.support > 0.9


def test_the_ground_is_found_beside_an_obstacle_and_again_for_the_same_frame() -> None:
    """A box standing on the road in front of the camera takes a third of the matches."""
    rng = np.random.default_rng(4)
    matches = ground_disparity(0.5) + rng.normal(0.0, 0.1, (HEIGHT, WIDTH)).astype(np.float32)
    matches[70:128, 150:290] = 6.0  # a fronto-parallel face, 1.7 m away
    first = fit_ground_plane(matches, K, FX_BASELINE)
    assert first is not None and first.height_m(K, FX_BASELINE) == pytest.approx(0.5, rel=0.02)
    assert fit_ground_plane(matches.copy(), K, FX_BASELINE) == first  # seeded: the same plane


@pytest.mark.parametrize(
    "what, matches",
    [
        ("a wall that fills the view", np.full((HEIGHT, WIDTH), 3.0, np.float32)),
        ("ground 6 m below the camera", ground_disparity(6.0)),
        ("a camera rolled by 45 degrees", ground_disparity(0.3, roll=1.0)),
        ("too few matches", np.where(np.arange(WIDTH) < 2, ground_disparity(0.3), np.nan)),
    ],
)
def test_no_ground_is_fitted_to_what_is_not_ground_under_a_camera(what, matches) -> None:
    assert fit_ground_plane(matches.astype(np.float32), K, FX_BASELINE) is None, what


def test_the_floor_holds_only_untrusted_pixels_below_the_horizon() -> None:
    plane = GroundPlane(0.0, 0.2, -0.2 * 64, 1.0)  # horizon at row 64, 4 px of disparity at 84
    ground = plane.disparity((HEIGHT, WIDTH))
    disparity = np.full((HEIGHT, WIDTH), 1.0, np.float32)  # farther than the ground below 69
    below = ground > 1.0

    floored = GroundFloor(plane, np.ones((HEIGHT, WIDTH), bool)).hold(disparity)
    assert np.array_equal(floored[below], ground[below])  # held at the ground
    assert np.array_equal(floored[~below], disparity[~below])  # nearer, or above the horizon
    trusted = GroundFloor(plane, np.zeros((HEIGHT, WIDTH), bool))
    assert np.array_equal(trusted.hold(disparity), disparity)
    obstacle = np.full((HEIGHT, WIDTH), 30.0, np.float32)  # nearer than the ground everywhere
    assert np.array_equal(GroundFloor(plane, np.ones_like(below)).hold(obstacle), obstacle)


def test_the_alignments_matches_are_held_and_the_unmatched_stay_unmatched() -> None:
    plane = GroundPlane(0.0, 0.2, -0.2 * 64, 1.0)  # horizon at row 64
    ground = plane.disparity((HEIGHT, WIDTH))
    matches = np.full((HEIGHT, WIDTH), 0.5, np.float32)  # farther than the ground below 67
    matches[:, :40] = np.nan
    held = GroundFloor(plane, np.ones((HEIGHT, WIDTH), bool)).hold_matches(matches)
    assert np.isnan(held[:, :40]).all()
    below = (ground > 0.5)[:, 40:]
    assert np.array_equal(held[:, 40:][below], ground[:, 40:][below])
    assert np.array_equal(held[:, 40:][~below], matches[:, 40:][~below])


def test_unmatched_pixels_and_matches_in_weak_texture_are_the_untrusted_ones() -> None:
    matches = ground_disparity(0.3)
    matches[100:, :200] = np.nan  # unmatched
    flat = np.full((HEIGHT, WIDTH), 128.0, np.float32)
    striped = np.tile(np.where(np.arange(WIDTH) % 4 < 2, 60.0, 200.0), (HEIGHT, 1))
    grey = np.where(np.arange(WIDTH) < WIDTH // 2, flat, striped).astype(np.float32)
    floor = GroundFloor.of_frame(matches, grey, K, FX_BASELINE, 2.0)
    assert floor is not None
    unmatched = ~np.isfinite(matches)
    assert floor.untrusted[unmatched].all()
    assert floor.untrusted[:, : WIDTH // 2 - 8].all()  # flat: too weak to match on
    striped_matches = ~unmatched & (np.arange(WIDTH) > WIDTH // 2 + 8)
    assert not floor.untrusted[striped_matches].any()
    only_unmatched = GroundFloor.of_frame(matches, grey, K, FX_BASELINE, 0.0)
    assert np.array_equal(only_unmatched.untrusted, unmatched)
    assert GroundFloor.of_frame(np.full_like(matches, 3.0), grey, K, FX_BASELINE, 2.0) is None


def test_texture_is_the_horizontal_gradient_a_match_needs() -> None:
    flat = np.full((32, 64), 100.0, np.float32)
    vertical_stripes = np.tile(np.where(np.arange(64) % 4 < 2, 60.0, 200.0), (32, 1))
    horizontal_stripes = np.tile(np.where(np.arange(32) % 4 < 2, 60.0, 200.0)[:, None], (1, 64))
    assert texture(flat).max() == 0.0
    assert texture(vertical_stripes)[4:-4, 4:-4].min() > 20.0
    assert texture(horizontal_stripes).max() < 1e-3  # nothing to match along a row
