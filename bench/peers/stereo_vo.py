"""A classical feature-based stereo VO on OpenCV: the peer SGANVO is compared against.

Per frame: Shi-Tomasi corners on the previous left image, triangulated from the rectified
pair by pyramidal KLT along the epipolar line (forward-backward checked), tracked into the
current left image by KLT, then ``solvePnPRansac`` and a Levenberg-Marquardt refinement on the
inliers. Corners are re-detected every frame, so there is no map and no loop closure (the
paper's ORB-SLAM comparison also has none). Benchmark code, not a user feature.
"""

from __future__ import annotations

import argparse
import logging
import sys
from dataclasses import dataclass

import cv2
import numpy as np

from sganvo_ros.data import DataError, open_stereo_source
from sganvo_ros.pose_file import write_poses

LOG = logging.getLogger("stereo_vo")


@dataclass
class StereoVOConfig:
    max_corners: int = 600
    quality_level: float = 0.005
    min_distance: int = 6
    klt_window: int = 21
    klt_levels: int = 3
    max_epipolar_error_px: float = 1.0
    max_fb_error_px: float = 0.5
    min_disparity_px: float = 0.5
    max_depth_m: float = 80.0
    ransac_reprojection_px: float = 1.5
    min_inliers: int = 12


class StereoVO:
    """Frame-to-frame stereo odometry; ``step`` returns ``T_world_cam`` of the current frame."""

    def __init__(self, intrinsics: np.ndarray, baseline: float, config: StereoVOConfig) -> None:
        self.intrinsics = np.asarray(intrinsics, dtype=np.float64)
        self.baseline = float(baseline)
        self.config = config
        self._klt = dict(
            winSize=(config.klt_window, config.klt_window),
            maxLevel=config.klt_levels,
            criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01),
        )
        self._previous: tuple[np.ndarray, np.ndarray] | None = None
        self._pose = np.eye(4)
        self._last_motion = np.eye(4)  # T_prev_cur, reused when tracking fails
        self.failures = 0

    def step(self, left_rgb: np.ndarray, right_rgb: np.ndarray) -> np.ndarray:
        left = cv2.cvtColor(left_rgb, cv2.COLOR_RGB2GRAY)
        right = cv2.cvtColor(right_rgb, cv2.COLOR_RGB2GRAY)
        if self._previous is not None:
            motion = self._estimate_motion(*self._previous, left)
            if motion is None:
                self.failures += 1
                motion = self._last_motion
            self._last_motion = motion
            self._pose = self._pose @ motion
        self._previous = (left, right)
        return self._pose.copy()

    def _track(self, image_a, image_b, points):
        """KLT from a to b with a forward-backward check; returns the kept subset."""
        forward, status_f, _ = cv2.calcOpticalFlowPyrLK(
            image_a, image_b, points, None, **self._klt
        )
        back, status_b, _ = cv2.calcOpticalFlowPyrLK(image_b, image_a, forward, None, **self._klt)
        fb_error = np.linalg.norm(points - back, axis=-1).ravel()
        ok = (status_f.ravel() == 1) & (status_b.ravel() == 1)
        ok &= fb_error < self.config.max_fb_error_px
        return forward, ok

    def _triangulate(self, left, right, corners):
        """Points in the left camera from their stereo disparity."""
        matched, ok = self._track(left, right, corners)
        disparity = corners[:, 0, 0] - matched[:, 0, 0]
        ok &= np.abs(corners[:, 0, 1] - matched[:, 0, 1]) < self.config.max_epipolar_error_px
        ok &= disparity > self.config.min_disparity_px
        fx, fy = self.intrinsics[0, 0], self.intrinsics[1, 1]
        cx, cy = self.intrinsics[0, 2], self.intrinsics[1, 2]
        depth = fx * self.baseline / np.where(ok, disparity, 1.0)
        ok &= depth < self.config.max_depth_m
        u, v = corners[:, 0, 0], corners[:, 0, 1]
        points = np.stack([(u - cx) / fx * depth, (v - cy) / fy * depth, depth], axis=-1)
        return points, ok

    def _estimate_motion(self, prev_left, prev_right, left) -> np.ndarray | None:
        cfg = self.config
        corners = cv2.goodFeaturesToTrack(
            prev_left, cfg.max_corners, cfg.quality_level, cfg.min_distance
        )
        if corners is None or len(corners) < cfg.min_inliers:
            return None
        corners = corners.astype(np.float32)
        points, ok_stereo = self._triangulate(prev_left, prev_right, corners)
        tracked, ok_track = self._track(prev_left, left, corners)
        ok = ok_stereo & ok_track
        if ok.sum() < cfg.min_inliers:
            return None
        object_points = points[ok].astype(np.float64)
        image_points = tracked[ok, 0].astype(np.float64)
        found, rvec, tvec, inliers = cv2.solvePnPRansac(
            object_points,
            image_points,
            self.intrinsics,
            None,
            reprojectionError=cfg.ransac_reprojection_px,
            iterationsCount=200,
            flags=cv2.SOLVEPNP_ITERATIVE,
        )
        if not found or inliers is None or len(inliers) < cfg.min_inliers:
            return None
        idx = inliers.ravel()
        rvec, tvec = cv2.solvePnPRefineLM(
            object_points[idx], image_points[idx], self.intrinsics, None, rvec, tvec
        )
        t_cur_prev = np.eye(4)
        t_cur_prev[:3, :3] = cv2.Rodrigues(rvec)[0]
        t_cur_prev[:3, 3] = tvec.ravel()
        return np.linalg.inv(t_cur_prev)


def run_stereo_vo(frames, config: StereoVOConfig | None = None) -> tuple[np.ndarray, int]:
    """Run the peer over ``StereoFrame``s; returns ``[N, 4, 4]`` poses and the failure count."""
    vo: StereoVO | None = None
    poses = []
    for frame in frames:
        if vo is None:
            vo = StereoVO(frame.intrinsics, frame.baseline, config or StereoVOConfig())
        poses.append(vo.step(frame.left, frame.right))
    return np.stack(poses), (vo.failures if vo else 0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", help="a stereo bag or a KITTI odometry root")
    parser.add_argument("--sequence", default=None, help="KITTI sequence, e.g. 09")
    parser.add_argument("--out", required=True, help="KITTI-format trajectory file to write")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        poses, failures = run_stereo_vo(open_stereo_source(args.source, sequence=args.sequence))
    except DataError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    write_poses(args.out, poses)
    LOG.info("%d frames, %d tracking failures -> %s", len(poses), failures, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
