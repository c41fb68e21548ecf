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


def _blob(size: tuple[int, int], centre: tuple[float, float], sigma: float) -> np.ndarray:
    """Draw a grey Gaussian spot ``[H, W, 3]`` uint8 at the sub-pixel ``centre`` (u, v)."""
    v, u = np.mgrid[: size[1], : size[0]].astype(np.float64)
    spot = np.exp(-((u - centre[0]) ** 2 + (v - centre[1]) ** 2) / (2 * sigma**2))
    return np.repeat((255 * spot).round().astype(np.uint8)[..., None], 3, axis=2)


def _centroid(image: np.ndarray) -> tuple[float, float]:
    weight = image[..., 0].astype(np.float64)
    v, u = np.mgrid[: image.shape[0], : image.shape[1]]
    return float((u * weight).sum() / weight.sum()), float((v * weight).sum() / weight.sum())


@pytest.mark.parametrize("mode", ["crop", "stretch"])
@pytest.mark.parametrize("size", [(640, 480), (1241, 376), (320, 240)])
def test_a_point_lands_where_the_resized_image_shows_it(mode, size):
    """The network-size K projects a 3-D point to where the fitted image has it.

    Checked against the image the fit makes, not against a formula: a principal point scaled
    as ``c s`` alone is ``(1 - s) / 2`` px off (0.18 px for a 640-px camera).
    """
    k = np.array([[0.6 * size[0], 0.0, (size[0] - 1) / 2 + 3.3],
                  [0.0, 0.6 * size[0], (size[1] - 1) / 2 - 2.1], [0.0, 0.0, 1.0]])  # fmt: skip
    fit = InputFit.choose(size, NETWORK, mode)
    k_net = fit.intrinsics(k)
    for point in ([0.4, 0.1, 10.0], [-0.9, -0.2, 6.0]):
        u, v, w = k @ np.array(point)
        image = _blob(size, (u / w, v / w), sigma=4.0 * size[0] / NETWORK[0])
        expected_u, expected_v, expected_w = k_net @ np.array(point)
        found = _centroid(fit.image(image))
        expected = (expected_u / expected_w, expected_v / expected_w)
        np.testing.assert_allclose(found, expected, atol=0.03)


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
