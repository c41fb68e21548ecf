"""Camera drives for the synthetic world: smooth random ones, or a given KITTI trajectory.

A drive is the left camera's poses (``T_world_cam``, the first frame at the origin, KITTI's
convention: x right, y down, z forward), their times, and the road centreline the world is
built along, at camera height, extended before the first and after the last frame so that
every frame sees road ahead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PATH_STEP_M = 1.0
PATH_BEHIND_M = 30.0
PATH_AHEAD_M = 150.0
LATERAL_ACCEL = 2.0  # m/s^2: speed in a turn is capped to sqrt(a / curvature)
ACCEL = 1.5  # m/s^2


@dataclass(frozen=True)
class Drive:
    poses: np.ndarray
    times: np.ndarray
    path: np.ndarray


def rotation_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rotation_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _curvature_profile(length: float, step: float, rng: np.random.Generator) -> np.ndarray:
    """Curvature every ``step`` metres: straights and turns of 25-90 deg, eased in and out."""
    curvature = np.zeros(int(np.ceil(length / step)) + 1)
    s = rng.uniform(40.0, 90.0)
    while s < length:
        angle = np.radians(rng.uniform(25.0, 90.0)) * rng.choice([-1.0, 1.0])
        radius = rng.uniform(15.0, 45.0)
        turn = abs(angle) * radius
        start, stop = int(s / step), int((s + turn) / step)
        curvature[start:stop] = np.sign(angle) / radius
        s += turn + rng.uniform(30.0, 120.0)
    window = max(1, int(10.0 / step))
    kernel = np.ones(window) / window
    return np.convolve(curvature, kernel, mode="same")


def _smooth_wobble(times: np.ndarray, amplitude: float, rng: np.random.Generator) -> np.ndarray:
    """Return a few slow sinusoids, zero at the first frame: the car body's pitch or roll."""
    wobble = np.zeros_like(times)
    for _ in range(3):
        period = rng.uniform(2.0, 8.0)
        phase = rng.uniform(0.0, 2 * np.pi)
        wobble += np.sin(2 * np.pi * times / period + phase)
    wobble = wobble - wobble[0]
    return amplitude * wobble / 3.0


def random_drive(frames: int, seed: int, rate_hz: float = 10.0) -> Drive:
    """Return a smooth random drive of ``frames`` frames: turns, and speeds of 4-13 m/s."""
    if frames < 1:
        raise ValueError(f"a drive needs at least one frame, got {frames}")
    rng = np.random.default_rng([seed, 1])
    dt = 1.0 / rate_hz
    times = np.arange(frames) * dt
    max_length = frames * dt * 13.0 + PATH_AHEAD_M
    step = 0.25
    curvature = _curvature_profile(max_length, step, rng)
    heading = np.concatenate([[0.0], np.cumsum(curvature[:-1]) * step])
    grid = np.arange(curvature.size) * step
    x = np.concatenate([[0.0], np.cumsum(np.sin(heading[:-1])) * step])
    z = np.concatenate([[0.0], np.cumsum(np.cos(heading[:-1])) * step])

    arclength = np.zeros(frames)
    speed = rng.uniform(6.0, 10.0)
    target = rng.uniform(4.0, 13.0)
    next_change = rng.uniform(3.0, 8.0)
    lookahead = int(20.0 / step)
    for i in range(1, frames):
        if times[i] >= next_change:
            target = rng.uniform(4.0, 13.0)
            next_change += rng.uniform(3.0, 8.0)
        here = min(int(arclength[i - 1] / step), curvature.size - 1)
        bend = np.abs(curvature[here : here + lookahead]).max(initial=1e-6)
        wanted = min(target, np.sqrt(LATERAL_ACCEL / max(bend, 1e-6)))
        speed += np.clip(wanted - speed, -ACCEL * dt, ACCEL * dt)
        arclength[i] = arclength[i - 1] + speed * dt

    pitch = _smooth_wobble(times, np.radians(0.4), rng)
    roll = _smooth_wobble(times, np.radians(0.4), rng)
    poses = np.tile(np.eye(4), (frames, 1, 1))
    frame_heading = np.interp(arclength, grid, heading)
    poses[:, 0, 3] = np.interp(arclength, grid, x)
    poses[:, 2, 3] = np.interp(arclength, grid, z)
    for i in range(frames):
        poses[i, :3, :3] = (
            rotation_y(frame_heading[i]) @ rotation_x(pitch[i]) @ rotation_z(roll[i])
        )

    ahead = np.arange(0.0, min(arclength[-1] + PATH_AHEAD_M, grid[-1]), PATH_STEP_M)
    forward = np.stack(
        [np.interp(ahead, grid, x), np.zeros_like(ahead), np.interp(ahead, grid, z)], 1
    )
    behind = np.arange(PATH_BEHIND_M, 0.0, -PATH_STEP_M)
    back = np.stack([np.zeros_like(behind), np.zeros_like(behind), -behind], 1)
    return Drive(poses=poses, times=times, path=np.concatenate([back, forward]))


def _resample(points: np.ndarray, step: float) -> np.ndarray:
    """Points every ``step`` metres along a polyline (standing still leaves no trace)."""
    lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
    keep = np.concatenate([[True], lengths > 1e-6])
    points = points[keep]
    if len(points) < 2:
        return points
    arclength = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    samples = np.arange(0.0, arclength[-1], step)
    return np.stack([np.interp(samples, arclength, points[:, k]) for k in range(3)], axis=1)


def _horizontal_direction(vector: np.ndarray) -> np.ndarray:
    flat = np.array([vector[0], 0.0, vector[2]])
    norm = np.linalg.norm(flat)
    return flat / norm if norm > 1e-9 else np.array([0.0, 0.0, 1.0])


def trajectory_drive(poses: np.ndarray, rate_hz: float = 10.0) -> Drive:
    """Drive along given camera poses (a KITTI poses file) unchanged, at ``rate_hz``."""
    poses = np.asarray(poses, dtype=np.float64)
    positions = poses[:, :3, 3]
    path = _resample(positions, PATH_STEP_M)
    if len(path) >= 2:
        start_dir = _horizontal_direction(path[min(5, len(path) - 1)] - path[0])
        end_dir = _horizontal_direction(path[-1] - path[max(0, len(path) - 6)])
    else:
        start_dir = end_dir = _horizontal_direction(poses[-1, :3, 2])
        path = positions[-1:].copy()
    behind = path[0] - np.arange(PATH_BEHIND_M, 0.0, -PATH_STEP_M)[:, None] * start_dir
    ahead = path[-1] + np.arange(PATH_STEP_M, PATH_AHEAD_M, PATH_STEP_M)[:, None] * end_dir
    times = np.arange(len(poses)) / rate_hz
    return Drive(poses=poses.copy(), times=times, path=np.concatenate([behind, path, ahead]))
