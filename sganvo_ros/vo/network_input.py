"""How a camera image of any size and shape is brought to the network's input size.

Why: the network was trained on KITTI-shaped images (416x128, about 3.25:1, square pixels).
A robot's stereo camera is 4:3 or 16:9. Stretching a 640x480 image to 416x128 squashes it
2.4 times vertically: the network, the stereo matcher and the refinement then see pixels
2.4 times taller than wide, and objects shaped as nothing they were trained on. The default
fit (``crop``) cuts the centred band of the network's aspect out of the image first, then
resizes it, so pixels stay square and the scene keeps the shapes it has. Wide-angle robot
cameras (a ZED's 80 degrees) then show the network nearly the horizontal field of view KITTI
does (81 degrees); what the crop loses is the top and bottom of the image, sky and the ground
at the robot's feet. ``stretch`` is the plain resize of earlier versions.

The intrinsics follow exactly: the crop moves the principal point, the resize scales ``fx``
by the width ratio and ``fy`` by the height ratio and moves the principal point as it moves
a pixel centre (:func:`sganvo_ros.geometry.scale_intrinsics`), so the depth the odometer
returns and its intrinsics describe the same rays as the camera's pixels inside the crop.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch

from sganvo_ros.geometry import scale_intrinsics

INPUT_FITS = ("crop", "stretch")


def check_input_fit(mode: str) -> None:
    """Raise a one-line ``ValueError`` unless ``mode`` is one of :data:`INPUT_FITS`."""
    if mode not in INPUT_FITS:
        raise ValueError(f"input_fit must be one of {', '.join(INPUT_FITS)}, got {mode!r}")


@dataclass(frozen=True)
class InputFit:
    """The part of the input the network sees (``crop``, input pixels) and its size there."""

    crop: tuple[int, int, int, int]  # x0, y0, width, height in the input image
    size: tuple[int, int]  # (width, height) of the network input

    @classmethod
    def choose(cls, image_size: tuple[int, int], network_size: tuple[int, int], mode: str):
        """Return the fit of an input of ``image_size`` (width, height) to ``network_size``."""
        check_input_fit(mode)
        width, height = image_size
        if mode == "stretch":
            return cls((0, 0, width, height), network_size)
        aspect = network_size[0] / network_size[1]
        crop_width = min(width, round(height * aspect))
        crop_height = min(height, round(width / aspect))
        x0, y0 = (width - crop_width) // 2, (height - crop_height) // 2
        return cls((x0, y0, crop_width, crop_height), network_size)

    @property
    def scale(self) -> tuple[float, float]:
        return self.size[0] / self.crop[2], self.size[1] / self.crop[3]

    def image(self, image: np.ndarray) -> np.ndarray:
        """Crop and resize ``image`` (area averaging when it shrinks)."""
        window = cropped(image, self.crop)
        width, height = self.crop[2:]
        shrinking = self.size[0] < width and self.size[1] < height
        interpolation = cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR
        return cv2.resize(window, self.size, interpolation=interpolation)

    def intrinsics(self, intrinsics: np.ndarray) -> np.ndarray:
        """``K`` of the network input from the camera's ``K`` at the input size."""
        k = np.array(intrinsics, dtype=np.float64)
        k[0, 2] -= self.crop[0]
        k[1, 2] -= self.crop[1]
        scale_x, scale_y = self.scale
        return scale_intrinsics(torch.from_numpy(k), scale_x, scale_y).numpy()



def cropped(image: np.ndarray, crop: tuple[int, int, int, int]) -> np.ndarray:
    """Return the part ``crop`` (x0, y0, width, height) of an input-size image or depth.

    What a ground-truth depth map is cut to before it is compared with the odometer's depth,
    which covers that part only (``OdometryEstimate.input_crop``).
    """
    x0, y0, width, height = crop
    return image[y0 : y0 + height, x0 : x0 + width]
