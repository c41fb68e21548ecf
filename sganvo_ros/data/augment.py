"""The paper's training augmentations, applied to a whole window so its geometry stays true.

* Colour jitter (Godard et al.): one random gamma, brightness and per-channel gain for every
  image of the window, left and right, so photometric losses still compare like with like.
* Small rotations: each frame's cameras are turned about their own centres by a small random
  rotation ``R_t``; the images are warped by ``K' R_t^T K^-1`` and the poses become
  ``T_world_cam R_t``, so the relative motions the pose network sees get new rotations.
  ``K'`` zooms the focal length just enough (a few percent for 1 degree) that every output
  pixel comes from the source image: a repeated-edge band would give the turn away.
  Both cameras of a frame turn alike, which is exact for the temporal geometry; the stereo
  pair stays rectified only up to ``sin(angle)`` (under 2% of the disparity for 1 degree).
* Left-right swap with horizontal flip (Godard et al.): the flipped right image becomes the
  left one and vice versa, which is the same rectified rig in the mirrored world; ``cx``
  becomes ``W - 1 - cx`` and the poses become the mirrored right camera's,
  ``S T_world_right S`` with ``S = diag(-1, 1, 1, 1)``. The baseline is unchanged.
* Time reversal (beyond the paper): the window played backwards, the same camera driving the
  same world in reverse, so every motion becomes its inverse. A pose network that reads
  the turn from how one image looks (where the road bends) instead of from how the two
  images differ gives the same answer both ways and is wrong in half the windows; the
  mirror flip cannot catch that, as it mirrors the road and the motion alike
  (``docs/model.md``, "The appearance shortcut").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from sganvo_ros.plain_dict import from_plain_dict, to_plain_dict

MIRROR = np.diag([-1.0, 1.0, 1.0, 1.0])


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class AugmentConfig:
    enabled: bool = False
    jitter_probability: float = 0.5
    gamma: tuple[float, float] = (0.8, 1.2)
    brightness: tuple[float, float] = (0.7, 1.4)
    colour: tuple[float, float] = (0.8, 1.2)
    rotation_probability: float = 0.5
    max_rotation_deg: float = 1.0
    swap_probability: float = 0.5
    reverse_probability: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ValueError(f"enabled must be true or false, got {self.enabled!r}")
        for name in (
            "jitter_probability",
            "rotation_probability",
            "swap_probability",
            "reverse_probability",
        ):
            value = getattr(self, name)
            if not (_is_number(value) and 0 <= value <= 1):
                raise ValueError(f"{name} must be a probability from 0 to 1, got {value!r}")
        for name in ("gamma", "brightness", "colour"):
            value = getattr(self, name)
            if not (
                isinstance(value, tuple | list)
                and len(value) == 2
                and all(_is_number(v) for v in value)
                and 0 < value[0] <= value[1]
            ):
                raise ValueError(f"{name} must be [low, high] with 0 < low <= high, got {value!r}")
        if not (_is_number(self.max_rotation_deg) and self.max_rotation_deg >= 0):
            raise ValueError(
                f"max_rotation_deg must be a finite number >= 0, got {self.max_rotation_deg!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        return to_plain_dict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> AugmentConfig:
        return from_plain_dict(cls, values)


@dataclass
class Window:
    """A window of stereo frames at network size: ``[N, H, W, 3]`` float32 images in [0, 1]."""

    left: np.ndarray
    right: np.ndarray
    intrinsics: np.ndarray
    baseline: float
    gt_pose: np.ndarray | None


def colour_jitter(window: Window, rng: np.random.Generator, config: AugmentConfig) -> Window:
    gamma = rng.uniform(*config.gamma)
    gain = rng.uniform(*config.brightness) * rng.uniform(*config.colour, size=3)

    def apply(images: np.ndarray) -> np.ndarray:
        return np.clip(np.power(images, gamma) * gain.astype(np.float32), 0.0, 1.0).astype(
            np.float32
        )

    return Window(
        apply(window.left), apply(window.right), window.intrinsics, window.baseline, window.gt_pose
    )


def rotation_homography(
    intrinsics: np.ndarray, rotation: np.ndarray, turned_intrinsics: np.ndarray | None = None
) -> np.ndarray:
    """Pixel map from a camera to the same camera turned by ``rotation`` (``R_old_new``).

    ``turned_intrinsics`` are the turned camera's (default: the same ``intrinsics``).
    """
    target = intrinsics if turned_intrinsics is None else turned_intrinsics
    return target @ rotation.T @ np.linalg.inv(intrinsics)


def zoomed(intrinsics: np.ndarray, zoom: float) -> np.ndarray:
    """Return the intrinsics with the focal lengths times ``zoom`` (principal point kept)."""
    out = intrinsics.copy()
    out[0, :2] *= zoom
    out[1, 1] *= zoom
    return out


def edge_free_zoom(
    intrinsics: np.ndarray, rotations: np.ndarray, width: int, height: int
) -> float:
    """Smallest zoom >= 1 at which every turned view sees only pixels of its source.

    A turned image warped at the same focal length has a band at its edge where the source
    had nothing, filled by repeating the edge; that band's width is the turn, a shortcut a
    pose network learns instead of the scene's motion (``docs/training.md``). A slightly
    longer focal length keeps every output pixel inside the source.
    """
    right, bottom = width - 1, height - 1
    corners = np.array([[0, 0, 1], [right, 0, 1], [0, bottom, 1], [right, bottom, 1]])

    def inside(zoom: float) -> bool:
        back = np.linalg.inv(zoomed(intrinsics, zoom))
        for rotation in rotations:
            source = intrinsics @ rotation @ back @ corners.T
            u, v = source[0] / source[2], source[1] / source[2]
            if (u < 0).any() or (u > right).any() or (v < 0).any() or (v > bottom).any():
                return False
        return True

    low, high = 1.0, 2.0
    if inside(low):
        return low
    for _ in range(30):
        middle = 0.5 * (low + high)
        low, high = (low, middle) if inside(middle) else (middle, high)
    return high


def rotate(window: Window, rotations: np.ndarray) -> Window:
    """Turn frame ``t``'s cameras by ``rotations[t]`` (``R_old_new``, one 3x3 per frame).

    The turned cameras share one focal length, zoomed just enough that no output pixel
    falls outside its source image (:func:`edge_free_zoom`); the window's intrinsics
    become theirs.
    """
    height, width = window.left.shape[1:3]
    zoom = edge_free_zoom(window.intrinsics, rotations, width, height)
    turned = zoomed(window.intrinsics, zoom)
    left, right = np.empty_like(window.left), np.empty_like(window.right)
    for t, rotation in enumerate(rotations):
        homography = rotation_homography(window.intrinsics, rotation, turned)
        for src, dst in ((window.left, left), (window.right, right)):
            dst[t] = cv2.warpPerspective(
                src[t],
                homography,
                (width, height),
                flags=cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_REPLICATE,
            )
    gt_pose = None
    if window.gt_pose is not None:
        gt_pose = window.gt_pose.copy()
        gt_pose[:, :3, :3] = window.gt_pose[:, :3, :3] @ rotations
    return Window(left, right, turned, window.baseline, gt_pose)


def swap_and_flip(window: Window, right_poses: np.ndarray | None) -> Window:
    """Mirror the rig: flipped right becomes left; ``right_poses`` are ``T_world_right``."""
    width = window.left.shape[2]
    intrinsics = window.intrinsics.copy()
    intrinsics[0, 1] = -intrinsics[0, 1]
    intrinsics[0, 2] = width - 1 - intrinsics[0, 2]
    gt_pose = None if right_poses is None else MIRROR @ right_poses @ MIRROR
    return Window(
        np.ascontiguousarray(window.right[:, :, ::-1]),
        np.ascontiguousarray(window.left[:, :, ::-1]),
        intrinsics,
        window.baseline,
        gt_pose,
    )


def reverse_time(window: Window) -> Window:
    """Play the window backwards: frame ``t`` becomes frame ``N - 1 - t``, poses alike."""
    gt_pose = None if window.gt_pose is None else window.gt_pose[::-1].copy()
    return Window(
        np.ascontiguousarray(window.left[::-1]),
        np.ascontiguousarray(window.right[::-1]),
        window.intrinsics,
        window.baseline,
        gt_pose,
    )


def augment_window(window: Window, config: AugmentConfig, rng: np.random.Generator) -> Window:
    """Apply the configured augmentations, each drawn with its probability from ``rng``."""
    if not config.enabled:
        return window
    frames = window.left.shape[0]
    unturned_poses = window.gt_pose
    turns = np.tile(np.eye(4), (frames, 1, 1))
    if config.max_rotation_deg > 0 and rng.random() < config.rotation_probability:
        limit = np.radians(config.max_rotation_deg)
        for t in range(frames):
            turns[t, :3, :3] = cv2.Rodrigues(rng.uniform(-limit, limit, size=3))[0]
        window = rotate(window, turns[:, :3, :3])
    if rng.random() < config.swap_probability:
        right_poses = None
        if unturned_poses is not None:
            # The right camera, turned about its own centre like the left one.
            left_right = np.eye(4)
            left_right[0, 3] = window.baseline
            right_poses = unturned_poses @ left_right @ turns
        window = swap_and_flip(window, right_poses)
    if rng.random() < config.jitter_probability:
        window = colour_jitter(window, rng, config)
    # Drawn only when enabled, so the windows of recipes without it stay as they were.
    if config.reverse_probability > 0 and rng.random() < config.reverse_probability:
        window = reverse_time(window)
    return window
