"""The paper's training augmentations, applied to a whole window so its geometry stays true.

* Colour jitter (Godard et al.): one random gamma, brightness and per-channel gain for every
  image of the window, left and right, so photometric losses still compare like with like.
* Small rotations: each frame's cameras are turned about their own centres by a small random
  rotation ``R_t``; the images are warped by ``K R_t^T K^-1`` and the poses become
  ``T_world_cam R_t``, so the relative motions the pose network sees get new rotations.
  Both cameras of a frame turn alike, which is exact for the temporal geometry; the stereo
  pair stays rectified only up to ``sin(angle)`` (under 2% of the disparity for 1 degree).
* Left-right swap with horizontal flip (Godard et al.): the flipped right image becomes the
  left one and vice versa, which is the same rectified rig in the mirrored world; ``cx``
  becomes ``W - 1 - cx`` and the poses become the mirrored right camera's,
  ``S T_world_right S`` with ``S = diag(-1, 1, 1, 1)``. The baseline is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from sganvo_ros.plain_dict import from_plain_dict, to_plain_dict

MIRROR = np.diag([-1.0, 1.0, 1.0, 1.0])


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


def rotation_homography(intrinsics: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Pixel map from a camera to the same camera turned by ``rotation`` (``R_old_new``)."""
    return intrinsics @ rotation.T @ np.linalg.inv(intrinsics)


def rotate(window: Window, rotations: np.ndarray) -> Window:
    """Turn frame ``t``'s cameras by ``rotations[t]`` (``R_old_new``, one 3x3 per frame)."""
    height, width = window.left.shape[1:3]
    left, right = np.empty_like(window.left), np.empty_like(window.right)
    for t, rotation in enumerate(rotations):
        homography = rotation_homography(window.intrinsics, rotation)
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
    return Window(left, right, window.intrinsics, window.baseline, gt_pose)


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
    return window
