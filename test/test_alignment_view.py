"""The wider view of stereo matching and the alignment: its fit, and disparities brought down."""

import numpy as np
import pytest

from sganvo_ros.vo.alignment_view import AlignmentView, alignment_fit, shrink_disparity
from sganvo_ros.vo.network_input import InputFit


def test_the_wider_fit_keeps_the_networks_crop_and_aspect():
    fit = InputFit.choose((1241, 376), (416, 128), "crop")
    wide = alignment_fit(fit, 832)
    assert wide.crop == fit.crop and wide.size == (832, 256)
    assert alignment_fit(fit, 5000).size[0] == fit.crop[2]  # at most the camera's resolution
    assert alignment_fit(fit, 0) is None and alignment_fit(fit, 416) is None


def test_a_small_camera_has_no_wider_view():
    fit = InputFit.choose((320, 240), (416, 128), "crop")  # its crop is 320 wide
    assert alignment_fit(fit, 832) is None


@pytest.mark.parametrize(("scale", "levels"), [(1.0, 0), (1.5, 1), (2.0, 1), (2.94, 2)])
def test_the_pyramid_gains_the_levels_of_the_wider_view(scale, levels):
    assert AlignmentView(None, None, None, None, scale).extra_levels == levels


def test_shrinking_averages_the_measured_pixels_and_scales_them():
    disparity = np.full((4, 8), 10.0, np.float32)
    disparity[:2, :2] = np.nan  # the top-left output pixel: nothing measured
    disparity[2:, 2] = np.nan  # the one below it: half measured
    disparity[2:, 3] = 14.0
    small = shrink_disparity(disparity, (4, 2))
    assert np.isnan(small[0, 0])
    assert small[1, 1] == pytest.approx(0.5 * 14.0)  # the mean of the measured half, halved
    np.testing.assert_allclose(small[0, 1:], 5.0)
    assert small.dtype == np.float32
