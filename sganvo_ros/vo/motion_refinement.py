"""Direct photometric refinement of the network's frame-to-frame motion.

Why: a pose network regresses motion in one shot and its rotation error accumulates fast,
while the depth network's output already defines a photometric cost that the motion must
minimise: the same ``I_t ≈ I_{t-1}(K T_prev_cur d_t K^-1 p)`` the network was trained on.
A few Gauss-Newton steps of direct image alignment (as in DSO and D3VO), started from the
network's motion and using the network's own depth of the current frame, find the motion
that best explains the two images under that depth. The network gives the starting point
(large motions, low texture) and the metric depth (so the scale); the alignment gives the
precision. The refined motion is kept only when it lowers the photometric error; the costs
before and after, and the residual left, come back with it, so the odometer can tell a frame
no motion explains (lost tracking) from one the alignment merely failed to improve.

Standing still is always a candidate (``try_still``): a camera that does not move is
explained best by no motion, and a network that predicts a step forward (it has seen
stationary frames rarely) must not drag the alignment into a local minimum a step away.

Coarse to fine over an image pyramid, on grey images, with Huber weights so occlusions and
moving objects count less. The Jacobian is analytic, for a left perturbation
``T <- exp(delta) T`` of ``T_prev_cur``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F

from sganvo_ros.geometry import (
    backproject,
    increment_to_mat,
    scale_intrinsics,
)
from sganvo_ros.plain_dict import from_plain_dict, to_plain_dict

MAX_BLUR_PX = 10.0  # a wider blur leaves nothing to align


@dataclass(frozen=True)
class RefinementConfig:
    """Gauss-Newton settings; ``iterations = 0`` turns the refinement off."""

    iterations: int = 20  # per pyramid level; most frames converge in fewer
    levels: int = 3  # pyramid levels, each half the size of the one below
    finest_level: int = 0  # the last level aligned: 0 = full size, 1 = half size (faster)
    # Iterations at full size (level 0) when coarser levels ran before it; -1 = ``iterations``.
    # The coarser levels have made the large moves: a couple of full-size steps add the
    # precision, and more of them cost time and fit the image noise.
    full_size_iterations: int = -1
    huber_delta: float = 0.04  # grey-level residual (images in [0, 1]) where weights fall off
    max_depth_m: float = 60.0  # farther pixels constrain rotation only weakly; leave them out
    damping: float = 1e-4  # Levenberg-Marquardt damping, relative to the Hessian diagonal
    converged: float = 1e-5  # stop a level once an increment moves no entry more than this
    # ... times this factor for each level above full size: a coarse level only steers the
    # finer ones, which take the motion to full precision (1 = the same test at every level).
    coarse_tolerance: float = 4.0
    try_still: bool = True  # standing still is a candidate too: kept when it explains more
    # A disparity noise assumed at each pixel (px of the aligned view; 0 = off): a pixel
    # weighs 1 / (1 + (depth_noise_px h / intensity_noise)^2), h its residual's change per
    # px of disparity, so points whose depth noise moves the residual more than the image
    # noise does (far points under parallax, on a narrow stereo pair) pull less.
    depth_noise_px: float = 0.0
    intensity_noise: float = 0.01  # residual spread of a tracked frame, images in [0, 1]
    # A Gaussian blur of both grey images first (its sigma in px of the aligned view; 0 =
    # off): across a fraction of a pixel of flow the bilinear warp biases the alignment
    # towards no motion (pixel locking), and a blur smooths that bias away.
    blur_px: float = 0.0
    # Leave out each point that lands, in the image it is warped into, where that image's own
    # depth is nearer by more than this disparity (px of the level; 0 = off): the background
    # that a nearer object uncovers as the camera moves, which the warp would otherwise put
    # on the object, and whose error a longer step explains (docs/odometer_accuracy.md, "An
    # occlusion test under the motion"). Needs the other image's depth (``source_depth``).
    occlusion_disparity_px: float = 0.0

    def __post_init__(self) -> None:
        if self.iterations < 0 or self.levels < 1 or not 0 <= self.finest_level < self.levels:
            raise ValueError(f"refinement needs iterations >= 0 and levels >= 1, got {self}")
        if self.full_size_iterations < -1:
            raise ValueError(
                f"refinement full_size_iterations must be -1 (as iterations) or >= 0, got {self}"
            )
        if not (self.depth_noise_px >= 0 and self.intensity_noise > 0):
            raise ValueError(
                f"refinement needs depth_noise_px >= 0 and intensity_noise > 0, got {self}"
            )
        if not (math.isfinite(self.coarse_tolerance) and self.coarse_tolerance >= 1):
            raise ValueError(
                f"refinement coarse_tolerance must be a factor >= 1, got {self.coarse_tolerance!r}"
            )
        if not (math.isfinite(self.occlusion_disparity_px) and self.occlusion_disparity_px >= 0):
            raise ValueError(
                "refinement occlusion_disparity_px must be 0 (off) or a disparity in px, got "
                f"{self.occlusion_disparity_px!r}"
            )
        if not (math.isfinite(self.blur_px) and 0 <= self.blur_px <= MAX_BLUR_PX):
            raise ValueError(
                f"refinement blur_px must be within [0, {MAX_BLUR_PX}], got {self.blur_px}"
            )

    def to_dict(self) -> dict[str, Any]:
        return to_plain_dict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RefinementConfig:
        return from_plain_dict(cls, data)


_MIN_DEPTH = 1e-3  # metres: points closer to the camera count as behind it (as in ``project``)
_BORDER_PX = 1e-3  # round-off at the image border must not invalidate a pixel
# Costs this close are a tie, and a tie goes to standing still: the float32 warp of two
# identical images leaves residuals of about 1e-6 (a 4000th of a grey level), so a motion
# of a micrometre can "beat" the identity by less than that
_STILL_COST_TIE = 1e-12


def _grey(image: torch.Tensor) -> torch.Tensor:
    return image.mean(dim=1, keepdim=True)


def blurred_noise_area(sigma_px: float) -> float:
    """Pixels over which a Gaussian blur of ``sigma_px`` correlates white noise: ``4 pi sigma^2``.

    At least 1 (no blur, or one too small to matter): the residuals of a blurred alignment
    are that many times fewer independent measurements than ``H`` counts.
    """
    return max(1.0, 4.0 * math.pi * sigma_px**2)


def gaussian_blur(grey: torch.Tensor, sigma_px: float) -> torch.Tensor:
    """Blur ``[1, 1, H, W]`` by a separable Gaussian of ``sigma_px`` (3 sigma wide)."""
    radius = max(1, math.ceil(3.0 * sigma_px))
    offsets = torch.arange(-radius, radius + 1, dtype=grey.dtype, device=grey.device)
    kernel = torch.exp(-0.5 * (offsets / sigma_px) ** 2)
    kernel = kernel / kernel.sum()
    padded = F.pad(grey, (radius, radius, 0, 0), mode="replicate")
    rows = F.conv2d(padded, kernel.view(1, 1, 1, -1))
    padded = F.pad(rows, (0, 0, radius, radius), mode="replicate")
    return F.conv2d(padded, kernel.view(1, 1, -1, 1))


def _gradients(image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Central differences in pixels (one-sided at the border)."""
    padded = F.pad(image, (1, 1, 1, 1), mode="replicate")
    gx = 0.5 * (padded[..., 1:-1, 2:] - padded[..., 1:-1, :-2])
    gy = 0.5 * (padded[..., 2:, 1:-1] - padded[..., :-2, 1:-1])
    return gx, gy


def _pyramid(image: torch.Tensor, levels: int) -> list[torch.Tensor]:
    out = [image]
    for _ in range(levels - 1):
        out.append(F.avg_pool2d(out[-1], 2))
    return out


def _depth_pyramid(depth: torch.Tensor, levels: int) -> list[torch.Tensor]:
    """Each level's depth is the mean of the finite depths below it; inf where there are none.

    So pixels the caller left out (``inf``) stay out at every level without pulling the
    depths of their neighbours.
    """
    finite = torch.isfinite(depth)
    total, count = torch.where(finite, depth, 0.0), finite.to(depth.dtype)
    out = [depth]
    for _ in range(levels - 1):
        total, count = F.avg_pool2d(total, 2), F.avg_pool2d(count, 2)
        out.append(torch.where(count > 0, total / count.clamp_min(1e-12), math.inf))
    return out


@dataclass(frozen=True)
class RefinementResult:
    """The motion to use and what the alignment saw; costs are :func:`photometric_error`'s."""

    motion: torch.Tensor  # [4, 4]: the refined motion when kept, else the start
    kept: bool  # the refinement lowered the cost and ``motion`` is its result
    start_cost: float  # of the start; inf when no pixel of it overlaps the previous image
    end_cost: float  # of the refined motion, kept or not (= start_cost when turned off)
    residual: float  # mean |I_t - I_{t-1}(warp)| in [0, 1] under ``motion``; inf: no overlap
    # The undamped normal matrix J^T W J [6, 6] of the perturbation ``exp([rho, phi]) T``
    # at the last Gauss-Newton step below full size (at full size when none ran there:
    # :func:`_covariance_step`), and the weighted residual variance there: what the covariance
    # of a kept refinement is made of (:mod:`sganvo_ros.vo.covariance`). None when no step ran.
    # On blurred images the variance is counted once per pixel the blur makes a residual's
    # noise share (:func:`blurred_noise_area`), since ``H`` counts every pixel as independent.
    normal_matrix: torch.Tensor | None = None
    residual_variance: float | None = None
    # At that step, ``S = sum_i (w_i g_i Z_i^2)^2 J_i J_i^T`` [6, 6], ``g_i`` the pixel's
    # intensity change per metre of its depth ``Z_i``: a disparity error of ``sigma_d`` px at
    # each pixel, independently, moves the perturbation by ``sigma_d^2 / (f_x b)^2 H^-1 S H^-1``
    # (``Z = f_x b / d``), which is how the covariance learns what the stereo depth's noise
    # does to the motion. It vanishes without parallax: a still camera's depth moves nothing.
    depth_sensitivity: torch.Tensor | None = None
    # And ``s = sum_i w_i g_i Z_i^2 J_i`` [6]: one disparity offset of ``sigma_c`` px shared by
    # every pixel moves the perturbation by ``sigma_c^2 / (f_x b)^2 H^-1 s s^T H^-1``.
    depth_offset_sensitivity: torch.Tensor | None = None


@dataclass(frozen=True)
class _Projection:
    """Where the current frame's points land in the previous image, and what is seen there."""

    sampled: torch.Tensor  # [C, N] the source's channels at the projected pixels
    valid: torch.Tensor  # [N] bool: inside the image and in front of the camera
    xn: torch.Tensor  # [N] normalised image coordinates x / z, y / z and 1 / z
    yn: torch.Tensor
    inv_z: torch.Tensor


@dataclass(frozen=True)
class _Occluders:
    """One level's nearest surface of the image warped into, and when a point is behind it."""

    nearest: torch.Tensor  # [1, 1, H, W] metres: the nearest known depth of each 3x3 pixels
    fx_baseline: float  # px m at this level
    disparity_px: float  # a point this much farther (in disparity) than the surface is hidden


def _occluder_pyramid(
    depth: torch.Tensor | None, levels: int, fx_baseline: float | None, disparity_px: float
) -> list[_Occluders | None]:
    """Each level's :class:`_Occluders` of ``depth`` (``inf`` = unknown), or Nones when off.

    A level keeps the nearest depth below it and then the nearest of each pixel's 3x3
    neighbours, so that a point landing beside a matched edge of a nearer object counts as
    behind it; unknown pixels hide nothing.
    """
    if depth is None or fx_baseline is None or disparity_px <= 0:
        return [None] * levels
    far = torch.where(torch.isfinite(depth), depth, torch.full_like(depth, math.inf))
    out = []
    for level in range(levels):
        if level > 0:
            far = -F.max_pool2d(-far, 2)
        nearest = -F.max_pool2d(-far, 3, stride=1, padding=1)
        out.append(_Occluders(nearest, fx_baseline * 0.5**level, disparity_px))
    return out


def _project_points(
    source: torch.Tensor,
    points: torch.Tensor,
    t_prev_cur: torch.Tensor,
    intrinsics: torch.Tensor,
    occluders: _Occluders | None = None,
) -> _Projection:
    """Move ``points`` ``[3, N]`` by ``t_prev_cur`` and sample ``source`` ``[1, C, H, W]`` there.

    Bilinear, as :func:`~sganvo_ros.geometry.inverse_warp` samples: the cost and the
    Gauss-Newton steps see the same warp. With ``occluders``, a point hidden behind a nearer
    surface of ``source``'s image is not valid.
    """
    _, channels, height, width = source.shape
    rotation = t_prev_cur[:3, :3].to(points.dtype)
    translation = t_prev_cur[:3, 3:].to(points.dtype)
    x, y, z = rotation @ points + translation
    inv_z = 1.0 / z.clamp_min(_MIN_DEPTH)
    xn, yn = x * inv_z, y * inv_z
    fx, fy, cx, cy = intrinsics[0, 0], intrinsics[1, 1], intrinsics[0, 2], intrinsics[1, 2]
    u, v = fx * xn + cx, fy * yn + cy
    grid = torch.stack([u * (2.0 / (width - 1)) - 1.0, v * (2.0 / (height - 1)) - 1.0], dim=-1)
    sampled = F.grid_sample(
        source, grid.view(1, 1, -1, 2), mode="bilinear", padding_mode="border",
        align_corners=True,
    ).view(channels, -1)  # fmt: skip
    valid = (u > -_BORDER_PX) & (u < width - 1 + _BORDER_PX)
    valid &= (v > -_BORDER_PX) & (v < height - 1 + _BORDER_PX)
    valid &= z > _MIN_DEPTH
    if occluders is not None:
        nearest = F.grid_sample(
            occluders.nearest, grid.view(1, 1, -1, 2).to(occluders.nearest.dtype),
            mode="nearest", padding_mode="border", align_corners=True,
        ).view(-1)  # fmt: skip
        nearer_px = occluders.fx_baseline * (1.0 / nearest - inv_z.to(nearest.dtype))
        valid &= ~(nearer_px > occluders.disparity_px)
    return _Projection(sampled, valid, xn, yn, inv_z)


def _points_photometric(
    previous: torch.Tensor,
    points: torch.Tensor,
    target: torch.Tensor,
    t_prev_cur: torch.Tensor,
    intrinsics: torch.Tensor,
    config: RefinementConfig,
    occluders: _Occluders | None = None,
) -> tuple[float, float]:
    """:func:`_photometric` of pixels gathered by :func:`_level_points` (``previous`` grey)."""
    projection = _project_points(previous, points, t_prev_cur, intrinsics, occluders)
    valid = projection.valid
    count = int(valid.sum())
    if count == 0:
        return math.inf, math.inf  # nothing of the current frame lands in the previous one
    residual = (projection.sampled[0] - target).abs()[valid]
    delta = config.huber_delta
    cost = torch.where(residual < delta, 0.5 * residual**2, delta * (residual - 0.5 * delta))
    return float(cost.sum()) / count, float(residual.sum()) / count


def _photometric(
    previous: torch.Tensor,
    current: torch.Tensor,
    depth: torch.Tensor,
    t_prev_cur: torch.Tensor,
    intrinsics: torch.Tensor,
    config: RefinementConfig,
) -> tuple[float, float]:
    """``(mean Huber cost, mean absolute residual)`` over valid pixels; inf, inf when none."""
    points, target = _level_points(depth, _grey(current), intrinsics, config)
    return _points_photometric(_grey(previous), points, target, t_prev_cur, intrinsics, config)


def photometric_error(
    previous: torch.Tensor,
    current: torch.Tensor,
    depth: torch.Tensor,
    t_prev_cur: torch.Tensor,
    intrinsics: torch.Tensor,
    config: RefinementConfig,
) -> float:
    """Mean Huber cost of ``|I_t - I_{t-1}(warp)|`` over valid pixels (grey, full size).

    Infinite when no pixel is valid: a motion that moves the frame out of view explains
    nothing, and must never pass as a perfect fit.
    """
    return _photometric(previous, current, depth, t_prev_cur, intrinsics, config)[0]


@dataclass(frozen=True)
class _Step:
    update: torch.Tensor  # [4, 4] exp(delta), to apply on the left
    normal_matrix: torch.Tensor  # [6, 6] J^T W J, undamped
    residual_variance: float  # sum(w r^2) / (valid pixels - 6)
    # What the depth sensitivity is made of, kept so that only the last step computes it:
    jacobian: torch.Tensor  # [N, 6] J_i
    weight: torch.Tensor  # [N] w_i
    rotation: torch.Tensor  # [3, 3] of the motion the step linearised at
    points: torch.Tensor  # [3, N] the level's back-projected pixels

    def depth_sensitivities(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``S`` and ``s`` of :class:`RefinementResult`, from one pass over the pixels.

        ``S = sum_i (w_i g_i Z_i^2)^2 J_i J_i^T`` (independent noise), ``s = sum_i w_i g_i
        Z_i^2 J_i`` (one shared offset).
        """
        depth_jacobian = _depth_jacobian(self.jacobian, self.rotation, self.points)
        scaled = self.jacobian * (self.weight * depth_jacobian)[:, None]
        return scaled.T @ scaled, scaled.sum(dim=0)


def _depth_jacobian(
    jacobian: torch.Tensor, rotation: torch.Tensor, points: torch.Tensor
) -> torch.Tensor:
    """``[N]`` ``g_i Z_i^2``: each pixel's intensity change per metre of its depth, times Z^2.

    A point at depth Z along its ray r moves by R r per metre: its intensity by the
    translation columns of J times R r, here times Z^2 (R r = R X / Z, so R X Z).
    """
    moved = (rotation @ points) * points[2]
    return (jacobian[:, :3] * moved.T.double()).sum(dim=1)


def _gauss_newton_step(
    source: torch.Tensor,
    target: torch.Tensor,
    points: torch.Tensor,
    t_prev_cur: torch.Tensor,
    intrinsics: torch.Tensor,
    config: RefinementConfig,
    fx_baseline: float | None = None,
    occluders: _Occluders | None = None,
) -> _Step | None:
    """One damped Gauss-Newton increment ``exp(delta)`` of ``t_prev_cur`` at one level.

    ``points``: the back-projected pixels of the current frame that have a depth ``[3, N]``
    (gathered once a level, :func:`_level_points`), ``target``: their grey values ``[N]``;
    ``source``: the previous grey image stacked with its x and y gradients. Pixels that leave
    the image get a zero weight instead of being gathered out: the sums are the same, and
    the step is a few dozen whole-array operations, which is what its time is spent on.
    """
    projection = _project_points(source, points, t_prev_cur, intrinsics, occluders)
    valid = projection.valid
    count = int(valid.sum())
    if count < 60:
        return None
    xn, yn, inv_z = projection.xn, projection.yn, projection.inv_z
    fx, fy = intrinsics[0, 0], intrinsics[1, 1]
    rotation = t_prev_cur[:3, :3].to(points.dtype)
    intensity, gx, gy = projection.sampled
    a, b = gx * fx, gy * fy
    s = -(a * xn + b * yn)
    # d(intensity)/d(delta) for T <- exp(delta) T: the image gradient times the projection's
    # Jacobian, written with the normalised coordinates (xn, yn) = (x, y) / z.
    jacobian = torch.stack(
        [a * inv_z, b * inv_z, s * inv_z, yn * s - b, a - xn * s, b * xn - a * yn], dim=1
    ).double()
    residual = (intensity - target).double()
    weight = torch.clamp(config.huber_delta / residual.abs().clamp_min(1e-12), max=1.0)
    weight = weight * valid
    if config.depth_noise_px > 0 and fx_baseline is not None:
        per_px = _depth_jacobian(jacobian, rotation, points) * (
            config.depth_noise_px / (fx_baseline * config.intensity_noise)
        )
        weight = weight / (1.0 + per_px**2)
    weighted = jacobian * weight[:, None]
    normal_matrix = jacobian.T @ weighted
    gradient = weighted.T @ residual
    damped = normal_matrix + config.damping * torch.diag(normal_matrix.diagonal())
    delta = -torch.linalg.solve(damped + 1e-9 * torch.eye(6), gradient)
    if not torch.isfinite(delta).all():
        return None
    variance = float((weight * residual**2).sum()) / (count - 6)
    update = increment_to_mat(delta)
    return _Step(update, normal_matrix, variance, jacobian, weight, rotation, points)


def _level_points(
    depth: torch.Tensor, target: torch.Tensor, intrinsics: torch.Tensor, config: RefinementConfig
) -> tuple[torch.Tensor, torch.Tensor]:
    """Return the pixels that take part at one level: back-projected ``[3, N]``, grey ``[N]``.

    Those without a depth below ``max_depth_m`` are left out once here, so that no
    Gauss-Newton step spends time on them (a third of the pixels remain under block
    matching's measurements).
    """
    usable = depth < config.max_depth_m
    points = backproject(torch.where(usable, depth, 0.0), intrinsics[None])[0]
    keep = usable.flatten()
    return points[:, keep], target.flatten()[keep]


def _level_iterations(level: int, config: RefinementConfig) -> int:
    """Gauss-Newton iterations at ``level``: ``full_size_iterations`` at a refined full size."""
    if level == 0 and config.levels > 1 and config.full_size_iterations >= 0:
        return config.full_size_iterations
    return config.iterations


def _covariance_step(last_steps: dict[int, _Step]) -> _Step | None:
    """Return the step to read the covariance at: the last one below full size, if any ran.

    The covariance's factors were calibrated at half size. A full-size ``H`` counts four
    times the pixels for about the same independent information (neighbouring pixels share
    their noise through the image's own blur, the interpolation and the matcher's block):
    read there, the covariance came out about six times too sure
    (``docs/odometer_accuracy.md``). The full-size steps still refine the motion.
    """
    coarser = [level for level in last_steps if level > 0]
    return last_steps[min(coarser)] if coarser else last_steps.get(0)


def _best_start(
    guesses: list[torch.Tensor],
    source: torch.Tensor,
    intrinsics: torch.Tensor,
    points: torch.Tensor,
    target: torch.Tensor,
    config: RefinementConfig,
    occluders: _Occluders | None = None,
) -> torch.Tensor:
    """Return the cheapest guess at the coarsest level (its stack, intrinsics and pixels)."""
    if len(guesses) == 1:
        return guesses[0]
    costs = [
        _points_photometric(source[:, :1], points, target, guess, intrinsics, config, occluders)[0]
        for guess in guesses
    ]
    return guesses[min(range(len(guesses)), key=costs.__getitem__)]


def refine_motion(
    previous: torch.Tensor,
    current: torch.Tensor,
    depth: torch.Tensor,
    t_prev_cur: torch.Tensor,
    intrinsics: torch.Tensor,
    config: RefinementConfig,
    alternatives: Sequence[torch.Tensor] = (),
    still: torch.Tensor | None = None,
    fx_baseline: float | None = None,
    source_depth: torch.Tensor | None = None,
) -> RefinementResult:
    """Refine ``t_prev_cur`` ``[4, 4]``: the motion to use, whether refined, and its costs.

    A kept refinement comes back as float64; with ``iterations = 0`` the start comes back
    as it is, with its cost and residual. ``alternatives``: other ``[4, 4]`` guesses (the
    odometer passes the last frame's motion); the alignment starts from whichever of them
    and ``t_prev_cur`` explains the coarsest level best, so a network that turns the wrong
    way in a sharp corner is outvoted by a camera that keeps turning. The result is still
    kept only when it explains the images better than ``t_prev_cur`` itself. ``still``: the
    ``[4, 4]`` that means "no motion" for ``try_still`` (the identity, unless ``previous`` is
    an older image than the last frame's: then the last frame's pose in it).
    ``fx_baseline``: the stereo rig's ``f_x b`` at this size (px m), which
    ``config.depth_noise_px`` and ``config.occlusion_disparity_px`` need; without it the
    pixels weigh by the image alone. ``source_depth``: ``[1, 1, H, W]`` metres of
    ``previous`` (``inf`` = unknown), for ``config.occlusion_disparity_px``; None: no point is
    taken for hidden.
    ``previous``/``current``: ``[1, 3, H, W]`` in [0, 1]; ``depth``: ``[1, 1, H, W]`` metres
    of the current frame, ``inf`` at pixels to leave out of the alignment; ``intrinsics``:
    ``[3, 3]`` at that size.
    """
    # Grey once: the costs below take grey images as they are (the mean of one channel).
    previous_grey, current_grey = _grey(previous), _grey(current)
    if config.blur_px > 0:
        previous_grey = gaussian_blur(previous_grey, config.blur_px)
        current_grey = gaussian_blur(current_grey, config.blur_px)
    # The full-size pixels with a depth, gathered once: the costs' and level 0's.
    full_size = _level_points(depth, current_grey, intrinsics, config)
    occluders = _occluder_pyramid(
        source_depth, config.levels, fx_baseline, config.occlusion_disparity_px
    )

    def cost(motion: torch.Tensor) -> tuple[float, float]:
        return _points_photometric(
            previous_grey, *full_size, motion, intrinsics, config, occluders[0]
        )

    start_cost, start_residual = cost(t_prev_cur)
    if config.iterations == 0:
        return RefinementResult(t_prev_cur, False, start_cost, start_cost, start_residual)
    sources = []
    for image in _pyramid(previous_grey, config.levels):
        gx, gy = _gradients(image)
        sources.append(torch.cat([image, gx, gy], dim=1))
    targets = _pyramid(current_grey, config.levels)
    depths = _depth_pyramid(depth, config.levels)
    gathered = {0: full_size}

    def level_pixels(level: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Return the level's intrinsics and its pixels with a depth, gathered once."""
        scale = 0.5**level
        k_level = scale_intrinsics(intrinsics, scale, scale)
        if level not in gathered:
            gathered[level] = _level_points(depths[level], targets[level], k_level, config)
        return k_level, *gathered[level]

    coarsest = config.levels - 1
    estimate = _best_start(
        [t_prev_cur, *alternatives], sources[coarsest], *level_pixels(coarsest), config,
        occluders[coarsest],
    ).double()  # fmt: skip  # float64, so composing increments keeps R orthonormal
    last_steps: dict[int, _Step] = {}  # each level's last step
    for level in reversed(range(config.finest_level, config.levels)):
        k_level, points, target = level_pixels(level)
        converged = config.converged * config.coarse_tolerance**level
        for _ in range(_level_iterations(level, config)):
            step = _gauss_newton_step(
                sources[level], target, points, estimate, k_level, config, fx_baseline,
                occluders[level],
            )  # fmt: skip
            if step is None:
                break
            last_steps[level] = step
            estimate = step.update @ estimate
            moved = (step.update - torch.eye(4, dtype=step.update.dtype)).abs().max()
            if moved < converged:
                break
    end_cost, end_residual = cost(estimate)
    last = _covariance_step(last_steps)
    normal_matrix = None if last is None else last.normal_matrix
    noise_area = blurred_noise_area(config.blur_px)
    variance = None if last is None else last.residual_variance * noise_area
    sensitivity, offset = (None, None) if last is None else last.depth_sensitivities()
    if config.try_still:
        still = torch.eye(4, dtype=estimate.dtype) if still is None else still.to(estimate)
        still_cost, still_residual = cost(still)
        if still_cost <= min(end_cost, start_cost) + _STILL_COST_TIE:
            estimate, end_cost, end_residual = still, still_cost, still_residual
    if end_cost < start_cost:
        return RefinementResult(
            estimate, True, start_cost, end_cost, end_residual, normal_matrix, variance,
            sensitivity, offset,
        )  # fmt: skip
    return RefinementResult(
        t_prev_cur, False, start_cost, end_cost, start_residual, normal_matrix, variance,
        sensitivity, offset,
    )  # fmt: skip
