"""Motion within a LiDAR sweep: constant-velocity interpolation of SE(3) motion and deskewing.

A relative motion `delta` (4x4, T_a^-1 T_b, from pose a to pose b over `interval_s`) is interpolated
decoupled, as `locbench.datasets.common.interpolate_poses` does: the rotation by slerp (its rotation
vector scaled), the translation linearly, both in frame a. So T_a @ interpolate_motion(delta, f) is
the pose a fraction f of the way from a to b (f outside [0, 1] extrapolates at constant velocity).
"""

from __future__ import annotations

import numpy as np


def interpolate_motion(delta: np.ndarray, fractions: np.ndarray | float) -> np.ndarray:
    """exp-like scaling of a relative motion: (K, 4, 4) transforms for fractions (K,) (a scalar
    gives one 4x4)."""
    from scipy.spatial.transform import Rotation

    f = np.asarray(fractions, dtype=np.float64)
    flat = np.atleast_1d(f)
    rotvec = Rotation.from_matrix(np.asarray(delta)[:3, :3]).as_rotvec()
    out = np.tile(np.eye(4), (len(flat), 1, 1))
    out[:, :3, :3] = Rotation.from_rotvec(flat[:, None] * rotvec[None]).as_matrix()
    out[:, :3, 3] = flat[:, None] * np.asarray(delta)[None, :3, 3]
    return out if f.ndim else out[0]


def neighbour_motion(poses: np.ndarray, times: np.ndarray, k: int) -> tuple[np.ndarray, float]:
    """The constant velocity at frame k of a trajectory (poses (M, 4, 4), times (M,) s): the motion
    T_a^-1 T_b from frame k to k + 1 (from k - 1 to k for the last frame) and its interval (s);
    (identity, 0) for a single frame."""
    if len(poses) < 2:
        return np.eye(4), 0.0
    a, b = (k, k + 1) if k + 1 < len(poses) else (k - 1, k)
    return np.linalg.inv(poses[a]) @ poses[b], float(times[b] - times[a])


def deskew_points(xyz: np.ndarray, point_times: np.ndarray, velocity: np.ndarray, interval_s: float,
                  reference_time_s: float = 0.0, bins: int = 1024) -> np.ndarray:
    """Move points measured at `point_times` (N,) s into the sensor frame at `reference_time_s`,
    assuming the constant motion `velocity` (T_prev^-1 T_current over `interval_s`).

    xyz (N, 3) in each point's own sensor frame; returns float32 (N, 3). Times are grouped into
    `bins` equal slots, the transform computed per slot rather than per point (a 0.1 s sweep in
    1024 slots: within 0.05 ms of each point's time, 1 mm at 18 m/s)."""
    xyz = np.asarray(xyz)
    t = np.asarray(point_times, dtype=np.float64)
    if len(t) == 0 or interval_s <= 0:
        return np.asarray(xyz, dtype=np.float32)
    lo, hi = float(t.min()), float(t.max())
    if hi - lo < 1e-9:
        slots = np.zeros(len(t), dtype=np.int64)
        centres = np.array([lo])
    else:
        slots = np.minimum(((t - lo) / (hi - lo) * bins).astype(np.int64), bins - 1)
        centres = lo + (np.arange(bins) + 0.5) * (hi - lo) / bins
    motions = interpolate_motion(velocity, (centres - reference_time_s) / interval_s)
    rotations, translations = motions[slots, :3, :3], motions[slots, :3, 3]
    return (np.einsum("nij,nj->ni", rotations, xyz) + translations).astype(np.float32)


def deskew_cloud(cloud, velocity: np.ndarray, interval_s: float):
    """A PointCloud whose points are moved into the sensor frame at the scan stamp (constant
    `velocity` over `interval_s`, see `deskew_points`); the cloud itself when it has no per-point
    times. The result carries no per-point times (it is deskewed)."""
    from locbench.types import PointCloud

    if cloud.point_times is None or interval_s <= 0:
        return cloud
    points = np.array(cloud.points, dtype=np.float32, copy=True)
    points[:, :3] = deskew_points(points[:, :3], cloud.point_times, velocity, interval_s)
    return PointCloud(points, cloud.timestamp)
