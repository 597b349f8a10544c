"""Adapter over KISS-ICP 1.3: the only module of `locbench_kiss` that imports kiss_icp.

`register(points)` returns T_odom_sensor (4x4 float64): the scan's pose in the odometry frame,
which is the first scan's sensor frame. Distances in metres.

Trap (NOTES section 7): the first KissICP instance's `max_num_threads` holds for the whole process.

Deskewing (scans with per-point times): KISS-ICP's own deskewer (its C++ Preprocessor) normalises
the times to [0, 1] over the sweep and moves each point by exp((s - 1) log(delta)), i.e. into the
sensor frame at the sweep's last point, with delta the motion over one sweep. KISS-ICP passes its
inter-frame motion as delta, right only when frames follow each other without gaps; here delta is
that motion scaled to the sweep's length (frames may be several sweeps apart, as in the quick town),
and the registered pose (at the sweep's end) is moved back to the scan stamp (t = 0).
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
                 max_num_threads: int = 1):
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

    def reset(self) -> None:
        self._odometry = KissICP(config=self._config)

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

    def register(self, points_sensor: np.ndarray, point_times: np.ndarray | None = None,
                 interval_s: float | None = None) -> np.ndarray:
        """T_odom_sensor at the scan stamp. With per-point times (s from the stamp) and the time since
        the previous scan, the scan is deskewed first (see the module doc)."""
        xyz = np.ascontiguousarray(points_sensor[:, :3], dtype=np.float64)
        span = float(np.ptp(point_times)) if point_times is not None and len(point_times) else 0.0
        if span <= 0 or not interval_s or interval_s <= 0:
            self._odometry.register_frame(xyz, np.array([]))
            return np.array(self._odometry.last_pose, dtype=np.float64)
        start, end = float(np.min(point_times)), float(np.max(point_times))
        sweep_motion = interpolate_motion(self._odometry.last_delta, span / interval_s)
        normalised = (np.asarray(point_times, dtype=np.float64) - start) / span
        deskewed = self._deskewer.preprocess(xyz, normalised, sweep_motion)  # frame at t = end
        self._odometry.register_frame(deskewed, np.array([]))
        T_odom_end = np.array(self._odometry.last_pose, dtype=np.float64)
        return T_odom_end @ interpolate_motion(self._odometry.last_delta, -end / interval_s)
