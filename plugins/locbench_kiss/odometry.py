"""Adapter over KISS-ICP 1.3: the only module of `locbench_kiss` that imports kiss_icp.

`register(points)` returns T_odom_sensor (4x4 float64): the scan's pose in the odometry frame,
which is the first scan's sensor frame. Distances in metres.

Trap (NOTES section 7): the first KissICP instance's `max_num_threads` holds for the whole process.
Deskewing needs per-point timestamps, which locbench's PointCloud does not carry; it is off.
"""

from __future__ import annotations

import numpy as np
from kiss_icp.config import load_config
from kiss_icp.kiss_icp import KissICP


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

    def register(self, points_sensor: np.ndarray) -> np.ndarray:
        xyz = np.ascontiguousarray(points_sensor[:, :3], dtype=np.float64)
        self._odometry.register_frame(xyz, np.array([]))
        return np.array(self._odometry.last_pose, dtype=np.float64)
