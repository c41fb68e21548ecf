"""Camera drives for the synthetic world: smooth random ones, or a given KITTI trajectory.

Random drives follow a named :class:`DriveProfile` (``PROFILES``): the default mixed drive,
sharp turns, stop-and-go and highway speeds, so a benchmark can stress one motion at a time;
and a robot's: a camera standing still (``still``), or one that stands a few seconds and then
creeps off at walking pace (``slow_start``), where odometry must report no motion while
it stands.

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


@dataclass(frozen=True)
class DriveProfile:
    """The ranges a random drive draws from; ``stop_every_s`` None means the car never stops.

    Turns and speeds are drawn from the seed's one stream in the same order for every
    profile, so the default profile's drives stay as they were; stops and the standing start
    (``stand_first_s``, None: the car is moving at frame 0) have streams of their own. A speed
    of 0 is a camera that never moves.
    """

    speed: tuple[float, float] = (4.0, 13.0)  # m/s, the targets drawn every few seconds
    start_speed: tuple[float, float] = (6.0, 10.0)
    turn_deg: tuple[float, float] = (25.0, 90.0)
    turn_radius_m: tuple[float, float] = (15.0, 45.0)
    straight_m: tuple[float, float] = (30.0, 120.0)
    lateral_accel: float = 2.0  # m/s^2: speed in a turn is capped to sqrt(a / curvature)
    accel: float = 1.5  # m/s^2, speeding up and braking
    stop_every_s: tuple[float, float] | None = None  # driving time between stops
    stop_for_s: tuple[float, float] = (2.0, 4.0)  # standing still, once stopped
    stand_first_s: tuple[float, float] | None = None  # standing still before driving off
    first_turn_m: tuple[float, float] = (40.0, 90.0)  # the straight road before the first turn


PROFILES = {
    "random": DriveProfile(),
    "sharp_turns": DriveProfile(
        speed=(5.0, 9.0),
        turn_deg=(90.0, 150.0),
        turn_radius_m=(7.0, 12.0),
        straight_m=(10.0, 30.0),
        lateral_accel=4.0,
    ),
    "stop_and_go": DriveProfile(speed=(5.0, 10.0), accel=2.5, stop_every_s=(4.0, 8.0)),
    "highway": DriveProfile(
        speed=(28.0, 32.0),
        start_speed=(29.0, 31.0),
        turn_deg=(5.0, 20.0),
        turn_radius_m=(500.0, 1000.0),
        straight_m=(100.0, 300.0),
        lateral_accel=3.0,
    ),
    "still": DriveProfile(speed=(0.0, 0.0), start_speed=(0.0, 0.0)),
    "slow_start": DriveProfile(
        speed=(0.3, 1.0),
        start_speed=(0.0, 0.0),
        turn_deg=(15.0, 40.0),
        turn_radius_m=(10.0, 20.0),
        straight_m=(5.0, 15.0),
        accel=0.3,
        stand_first_s=(2.0, 4.0),
        first_turn_m=(3.0, 8.0),
    ),
}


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


def _curvature_profile(
    length: float, step: float, rng: np.random.Generator, profile: DriveProfile
) -> np.ndarray:
    """Curvature every ``step`` metres: the profile's straights and turns, eased in and out."""
    curvature = np.zeros(int(np.ceil(length / step)) + 1)
    s = rng.uniform(*profile.first_turn_m)
    while s < length:
        angle = np.radians(rng.uniform(*profile.turn_deg)) * rng.choice([-1.0, 1.0])
        radius = rng.uniform(*profile.turn_radius_m)
        turn = abs(angle) * radius
        start, stop = int(s / step), int((s + turn) / step)
        curvature[start:stop] = np.sign(angle) / radius
        s += turn + rng.uniform(*profile.straight_m)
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


class _Stops:
    """When the car brakes to a stop and how long it stands: its own random stream."""

    def __init__(self, profile: DriveProfile, seed: int) -> None:
        self.profile = profile
        self.rng = np.random.default_rng([seed, 5])
        self.brake_at = self._draw(profile.stop_every_s) if profile.stop_every_s else np.inf
        self.standing_until: float | None = None

    def _draw(self, bounds: tuple[float, float]) -> float:
        return float(self.rng.uniform(*bounds))

    def braking(self, time: float, speed: float) -> bool:
        """Whether the car wants to stand still at ``time``, given its ``speed`` now."""
        if time < self.brake_at:
            return False
        if self.standing_until is None and speed == 0.0:
            self.standing_until = time + self._draw(self.profile.stop_for_s)
        if self.standing_until is not None and time >= self.standing_until:
            self.brake_at = time + self._draw(self.profile.stop_every_s)
            self.standing_until = None
            return False
        return True


def _stand_first(profile: DriveProfile, seed: int) -> float:
    """How long the car stands before it drives off (s), from a stream of its own."""
    if profile.stand_first_s is None:
        return 0.0
    return float(np.random.default_rng([seed, 6]).uniform(*profile.stand_first_s))


def random_drive(
    frames: int, seed: int, rate_hz: float = 10.0, profile: DriveProfile = PROFILES["random"]
) -> Drive:
    """Return a smooth random drive of ``frames`` frames along ``profile``'s turns and speeds."""
    if frames < 1:
        raise ValueError(f"a drive needs at least one frame, got {frames}")
    rng = np.random.default_rng([seed, 1])
    dt = 1.0 / rate_hz
    times = np.arange(frames) * dt
    max_length = frames * dt * profile.speed[1] + PATH_AHEAD_M
    step = 0.25
    curvature = _curvature_profile(max_length, step, rng, profile)
    heading = np.concatenate([[0.0], np.cumsum(curvature[:-1]) * step])
    grid = np.arange(curvature.size) * step
    x = np.concatenate([[0.0], np.cumsum(np.sin(heading[:-1])) * step])
    z = np.concatenate([[0.0], np.cumsum(np.cos(heading[:-1])) * step])

    arclength = np.zeros(frames)
    speed = rng.uniform(*profile.start_speed)
    speeds = np.full(frames, speed)
    target = rng.uniform(*profile.speed)
    next_change = rng.uniform(3.0, 8.0)
    lookahead = int(20.0 / step)
    stops = _Stops(profile, seed)
    drive_off = _stand_first(profile, seed)
    for i in range(1, frames):
        if times[i] >= next_change:
            target = rng.uniform(*profile.speed)
            next_change += rng.uniform(3.0, 8.0)
        here = min(int(arclength[i - 1] / step), curvature.size - 1)
        bend = np.abs(curvature[here : here + lookahead]).max(initial=1e-6)
        wanted = min(target, np.sqrt(profile.lateral_accel / max(bend, 1e-6)))
        if stops.braking(times[i], speed) or times[i] < drive_off:
            wanted = 0.0
        speed += np.clip(wanted - speed, -profile.accel * dt, profile.accel * dt)
        speeds[i] = speed
        arclength[i] = arclength[i - 1] + speed * dt

    moving = np.maximum(times - drive_off, 0.0)  # the body sways from driving off on
    pitch = _smooth_wobble(moving, np.radians(0.4), rng)
    roll = _smooth_wobble(moving, np.radians(0.4), rng)
    for i in np.flatnonzero(speeds[1:] == 0.0) + 1:  # a car standing still does not sway
        pitch[i], roll[i] = pitch[i - 1], roll[i - 1]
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
