"""Bringing images of any shape to the network: the crop, the resize and exact intrinsics."""

import numpy as np
import pytest

from sganvo_ros.vo.network_input import InputFit, check_input_fit, cropped

NETWORK = (416, 128)
ZED_K = np.array([[380.0, 0.0, 319.5], [0.0, 380.0, 239.5], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize(
    ("size", "crop"),
    [
        ((640, 480), (0, 141, 640, 197)),  # 4:3: the centred band of rows
        ((848, 480), (0, 109, 848, 261)),
        ((1280, 720), (0, 163, 1280, 394)),
        ((416, 128), (0, 0, 416, 128)),  # the network's own shape: nothing cut
        ((2000, 400), (350, 0, 1300, 400)),  # wider than the network: columns are cut
    ],
)
def test_the_crop_is_the_centred_band_of_the_networks_aspect(size, crop):
    fit = InputFit.choose(size, NETWORK, "crop")
    assert fit.crop == crop and fit.size == NETWORK
    width, height = fit.crop[2:]
    assert abs(width / height - NETWORK[0] / NETWORK[1]) < 0.02  # square pixels stay square
    assert InputFit.choose(size, NETWORK, "stretch").crop == (0, 0, *size)


@pytest.mark.parametrize("mode", ["crop", "stretch"])
def test_a_point_lands_where_its_pixel_was_resized_to(mode):
    """The network-size K projects a 3-D point to the pixel the fit moved its image to."""
    fit = InputFit.choose((640, 480), NETWORK, mode)
    k_net = fit.intrinsics(ZED_K)
    rng = np.random.default_rng(0)
    points = np.stack([rng.uniform(-3, 3, 50), rng.uniform(-1, 1, 50), rng.uniform(4, 30, 50)])
    camera = ZED_K @ points
    network = k_net @ points
    u, v = camera[:2] / camera[2]
    x0, y0, width, height = fit.crop
    scale_x, scale_y = NETWORK[0] / width, NETWORK[1] / height
    np.testing.assert_allclose(network[0] / network[2], (u - x0) * scale_x, atol=1e-9)
    np.testing.assert_allclose(network[1] / network[2], (v - y0) * scale_y, atol=1e-9)


def test_the_image_is_cropped_then_resized():
    image = np.zeros((480, 640, 3), np.uint8)
    image[:141] = 255  # above the band: cut away
    image[141 + 197 :] = 255  # below it
    image[141:338, :320] = 100
    fit = InputFit.choose((640, 480), NETWORK, "crop")
    small = fit.image(image)
    assert small.shape == (128, 416, 3)
    assert small.max() <= 100 and small[:, :200].min() == 100 and small[:, 216:].max() == 0
    depth = np.arange(480 * 640, dtype=np.float32).reshape(480, 640)
    np.testing.assert_array_equal(cropped(depth, fit.crop), depth[141:338])


def test_an_unknown_fit_is_one_line():
    with pytest.raises(ValueError, match="input_fit must be one of crop, stretch"):
        check_input_fit("letterbox")
