"""Adapter over KISS-ICP 1.3: the only module of `locbench_kiss` that imports kiss_icp.

`register(points)` returns T_odom_sensor (4x4 float64): the scan's pose in the odometry frame,
which is the first scan's sensor frame. Distances in metres.

Trap (NOTES section 7): the first KissICP instance's `max_num_threads` holds for the whole process.

Deskewing (scans with per-point times): KISS-ICP's own deskewer (its C++ Preprocessor) normalises
the times to [0, 1] over the sweep and moves each point by exp((s - 1) log(delta)), i.e. into the
sensor frame at the sweep's last point, with delta the motion over one sweep. KISS-ICP passes its
inter-frame motion as delta, right only when frames follow each other without gaps, and the
last frame's motion alone feeds odometry errors back through the deskewing (on the distorted town:
0.42 m mean error against 0.15 m with the ground truth's motion). Here delta is the mean motion over
the last `deskew_baseline_frames` frames, scaled to the sweep's length (frames may be several
sweeps apart, as in the quick town), and the registered pose (KISS-ICP's is at the sweep's end) is
moved back to the scan stamp (t = 0) with the same mean motion.
"""

from __future__ import annotations

import numpy as np
from kiss_icp.config import load_config
from kiss_icp.kiss_icp import KissICP
from kiss_icp.preprocess import Preprocessor

from locbench.deskew import interpolate_motion


class KissOdometry:
    """Frame-to-local-map odometry. max_range_m / min_range_m crop the scan; voxel_size_m is
    KISS-ICP's local-map voxel (its own default is max_range / 100)."""

    def __init__(self, *, max_range_m: float, min_range_m: float, voxel_size_m: float,
                 max_num_threads: int = 1, deskew_baseline_frames: int = 5):
        config = load_config(None)  # a bare KISSConfig() leaves mapping.voxel_size None
        config.data.max_range = float(max_range_m)
        config.data.min_range = float(min_range_m)
        config.data.deskew = False
        config.mapping.voxel_size = float(voxel_size_m)
        config.registration.max_num_threads = int(max_num_threads)
        self._config = config
        self._odometry = KissICP(config=config)
        self._deskewer = Preprocessor(max_range=config.data.max_range, min_range=config.data.min_range,
                                      deskew=True, max_num_threads=int(max_num_threads))
        self._baseline = int(deskew_baseline_frames)
        self._track: list[tuple[float, np.ndarray]] = []  # (time s from the first scan, pose at the sweep end)

    def reset(self) -> None:
        self._odometry = KissICP(config=self._config)
        self._track = []

    def _mean_motion(self) -> tuple[np.ndarray, float]:
        """(motion, seconds) from the pose deskew_baseline_frames back to the latest one."""
        if len(self._track) < 2:
            return np.eye(4), 0.0
        (t0, p0), (t1, p1) = self._track[max(0, len(self._track) - 1 - self._baseline)], self._track[-1]
        return np.linalg.inv(p0) @ p1, t1 - t0

    def _remember(self, interval_s: float | None) -> None:
        t = self._track[-1][0] + interval_s if self._track and interval_s else 0.0
        if self._track and not interval_s:
            self._track = []  # no time since the previous scan: start the mean over
        self._track = self._track[-self._baseline:] + [(t, np.array(self._odometry.last_pose, dtype=np.float64))]

    def restart(self, points_sensor: np.ndarray, T_odom_sensor: np.ndarray, velocity: np.ndarray) -> None:
        """Forget the local map and start again from this scan, placed at T_odom_sensor (so the
        odometry frame stays the same), with `velocity` (T_prev^-1 T_current of one frame) as the
        motion prediction for the next scan. Used when the odometry has lost track."""
        self._odometry = KissICP(config=self._config)
        xyz = np.ascontiguousarray(points_sensor[:, :3], dtype=np.float64)
        frame = self._odometry.preprocessor.preprocess(xyz, np.array([]), np.eye(4))
        _, frame_downsample = self._odometry.voxelize(frame)
        pose = np.asarray(T_odom_sensor, dtype=np.float64)
        self._odometry.local_map.update(frame_downsample, pose)
        self._odometry.last_pose = pose.copy()
        self._odometry.last_delta = np.asarray(velocity, dtype=np.float64).copy()
        self._track = []

    def register(self, points_sensor: np.ndarray, point_times: np.ndarray | None = None,
                 interval_s: float | None = None) -> np.ndarray:
        """T_odom_sensor at the scan stamp. With per-point times (s from the stamp) and the time since
        the previous scan, the scan is deskewed first (see the module doc)."""
        xyz = np.ascontiguousarray(points_sensor[:, :3], dtype=np.float64)
        span = float(np.ptp(point_times)) if point_times is not None and len(point_times) else 0.0
        motion, motion_s = self._mean_motion()
        if span <= 0 or not interval_s or interval_s <= 0 or motion_s <= 0:
            self._odometry.register_frame(xyz, np.array([]))
            self._remember(interval_s)
            return np.array(self._odometry.last_pose, dtype=np.float64)
        start, end = float(np.min(point_times)), float(np.max(point_times))
        normalised = (np.asarray(point_times, dtype=np.float64) - start) / span
        deskewed = self._deskewer.preprocess(xyz, normalised, interpolate_motion(motion, span / motion_s))
        self._odometry.register_frame(deskewed, np.array([]))  # the pose of the sweep's end (t = end)
        self._remember(interval_s)
        motion, motion_s = self._mean_motion()
        return self._track[-1][1] @ interpolate_motion(motion, -end / motion_s)
