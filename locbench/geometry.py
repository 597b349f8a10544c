"""Rotations and rigid transforms (numpy only; scipy's Rotation is imported inside the functions
that use it).

Conventions (kept stable across the project):
- A pose is a 4x4 float64 SE(3) matrix T_target_source, by convention T_world_sensor: it maps
  sensor-frame points into the world frame. Stacks of poses are (K, 4, 4).
- Quaternions are w-first (w, x, y, z); functions that return one put it on the w >= 0 hemisphere.
- log q = arccos(w) * v / ||v|| (zero when v = 0); its norm is half the rotation angle.
- Euler angles are roll, pitch, yaw in radians with R = Rz(yaw) @ Ry(pitch) @ Rx(roll) (extrinsic
  x-y-z, the Oxford SDK / NCLT convention; scipy's Rotation.from_euler("xyz", [roll, pitch, yaw])).
- Yaw is the heading of the sensor's x axis in the world x-y plane, counter-clockwise from world x.
"""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np

from locbench.errors import PoseError


# -- quaternions ------------------------------------------------------------------------------
def quaternion_to_rotation(q_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix (3x3) of a quaternion (w, x, y, z); the quaternion is normalised first."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    norm = np.linalg.norm(q)
    if q.shape != (4,) or not np.isfinite(norm) or norm < 1e-12:
        raise PoseError(f"a quaternion must be 4 finite numbers with non-zero norm, got {q.tolist()}")
    w, x, y, z = q / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def rotation_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a 3x3 rotation matrix (Shepperd's method)."""
    r = np.asarray(rotation, dtype=np.float64)
    trace = np.trace(r)
    # Pick the largest of w, x, y, z to divide by, for numerical stability.
    candidates = [trace, r[0, 0], r[1, 1], r[2, 2]]
    k = int(np.argmax(candidates))
    if k == 0:
        s = np.sqrt(max(trace + 1.0, 0.0)) * 2
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    elif k == 1:
        s = np.sqrt(max(1.0 + r[0, 0] - r[1, 1] - r[2, 2], 0.0)) * 2
        q = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
    elif k == 2:
        s = np.sqrt(max(1.0 + r[1, 1] - r[0, 0] - r[2, 2], 0.0)) * 2
        q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
    else:
        s = np.sqrt(max(1.0 + r[2, 2] - r[0, 0] - r[1, 1], 0.0)) * 2
        q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def quaternion_log(q_wxyz: np.ndarray) -> np.ndarray:
    """log q = arccos(w) * v / ||v|| of a unit quaternion, after moving it to w >= 0; shape (3,)."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q)
    if q[0] < 0:
        q = -q
    v = q[1:]
    v_norm = np.linalg.norm(v)
    if v_norm < 1e-12:
        return np.zeros(3)
    return np.arccos(np.clip(q[0], -1.0, 1.0)) * v / v_norm


def quaternion_exp(log_q: np.ndarray) -> np.ndarray:
    """Inverse of `quaternion_log`: exp(u) = (cos ||u||, sin ||u|| * u / ||u||); safe at u = 0."""
    u = np.asarray(log_q, dtype=np.float64)
    if u.shape != (3,) or not np.all(np.isfinite(u)):
        raise PoseError(f"a log-quaternion must be 3 finite numbers, got {u.tolist()}")
    angle = np.linalg.norm(u)
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    q = np.concatenate([[np.cos(angle)], np.sin(angle) * u / angle])
    return q if q[0] >= 0 else -q


def mean_quaternion(quaternions: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted mean (w, x, y, z) of (K, 4) unit quaternions, each first sign-aligned with the first
    one, renormalised. weights (K,) should sum to 1. Close to the chordal mean for nearby rotations."""
    q = np.asarray(quaternions, dtype=np.float64)
    reference = q[0]
    aligned = np.array([x if np.dot(x, reference) >= 0 else -x for x in q])
    q_mean = np.einsum("i,ij->j", np.asarray(weights, dtype=np.float64), aligned)
    return q_mean / np.linalg.norm(q_mean)


# -- construction -----------------------------------------------------------------------------
def se3(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """4x4 float64 transform from a 3x3 rotation and a translation (3,) (metres). Not validated."""
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = np.asarray(translation, dtype=np.float64).reshape(3)
    return m


def euler_to_rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) @ Ry(pitch) @ Rx(roll) (radians), the Oxford SDK / NCLT convention; 3x3."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def xyzrpy_to_matrix(values: Iterable[float]) -> np.ndarray:
    """4x4 transform from (x, y, z, roll, pitch, yaw), metres and radians, R = Rz Ry Rx."""
    x, y, z, roll, pitch, yaw = [float(v) for v in values]
    return se3(euler_to_rotation(roll, pitch, yaw), [x, y, z])


def yaw_rotation(yaw_rad: float) -> np.ndarray:
    """4x4 rotation about the z axis by `yaw_rad` (counter-clockwise seen from above)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    return m


# -- reading rotations ------------------------------------------------------------------------
def yaw_of(matrix: np.ndarray) -> np.ndarray | float:
    """Yaw (rad, in (-pi, pi]) of rotations or poses of shape (..., 3, 3) or (..., 4, 4):
    atan2(R[1, 0], R[0, 0]), the heading of the sensor's x axis (exact for R = Rz Ry Rx)."""
    m = np.asarray(matrix, dtype=np.float64)
    return np.arctan2(m[..., 1, 0], m[..., 0, 0])


def rotation_angle(rotation: np.ndarray) -> float:
    """Angle (rad, in [0, pi]) of a 3x3 rotation: arccos((trace R - 1) / 2), clipped."""
    r = np.asarray(rotation, dtype=np.float64)
    return float(np.arccos(np.clip((np.trace(r[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))


# -- projection and means ---------------------------------------------------------------------
def nearest_rotation(matrix: np.ndarray) -> np.ndarray:
    """The rotation closest to a 3x3 matrix in the Frobenius norm: U diag(1, 1, det(U V^T)) V^T of
    its SVD M = U S V^T (the last factor turns a reflection into a proper rotation)."""
    u, _, vt = np.linalg.svd(np.asarray(matrix, dtype=np.float64))
    return u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt


def orthonormalize_pose(matrix: np.ndarray) -> np.ndarray:
    """A copy of a 4x4 pose with its rotation re-orthonormalised (`nearest_rotation`) and its last
    row set to [0, 0, 0, 1]: removes the float drift of long products of transforms."""
    m = np.array(matrix, dtype=np.float64)
    m[:3, :3] = nearest_rotation(m[:3, :3])
    m[3] = [0.0, 0.0, 0.0, 1.0]
    return m


def chordal_mean_rotation(rotations: np.ndarray) -> np.ndarray:
    """Chordal L2 mean of (K, 3, 3) rotations: the nearest rotation to their sum."""
    return nearest_rotation(np.asarray(rotations, dtype=np.float64).sum(axis=0))


def mean_pose(poses: np.ndarray) -> np.ndarray:
    """Mean of (K, 4, 4) poses: arithmetic mean translation, chordal L2 mean rotation; 4x4."""
    p = np.asarray(poses, dtype=np.float64)
    return se3(chordal_mean_rotation(p[:, :3, :3]), p[:, :3, 3].mean(axis=0))


# -- interpolation ----------------------------------------------------------------------------
def interpolate_poses(query_times: np.ndarray, times: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Poses (K, 4, 4) at `query_times` from samples (times (M,), poses (M, 4, 4)): linear in
    translation, slerp in rotation. Samples are sorted by time and repeated times dropped (the
    first kept). Query times must lie within [times[0], times[-1]]."""
    from scipy.spatial.transform import Rotation, Slerp

    times = np.asarray(times, dtype=np.float64)
    order = np.argsort(times, kind="stable")
    times, poses = times[order], np.asarray(poses)[order]
    keep = np.r_[True, np.diff(times) > 0]
    times, poses = times[keep], poses[keep]
    q = np.asarray(query_times, dtype=np.float64)
    out = np.tile(np.eye(4), (len(q), 1, 1))
    if len(times) == 1:
        out[:] = poses[0]
        return out
    slerp = Slerp(times, Rotation.from_matrix(poses[:, :3, :3]))
    out[:, :3, :3] = slerp(q).as_matrix()
    for axis in range(3):
        out[:, axis, 3] = np.interp(q, times, poses[:, axis, 3])
    return out


__all__ = ["quaternion_to_rotation", "rotation_to_quaternion", "quaternion_log", "quaternion_exp",
           "mean_quaternion", "se3", "euler_to_rotation", "xyzrpy_to_matrix", "yaw_rotation", "yaw_of",
           "rotation_angle", "nearest_rotation", "orthonormalize_pose", "chordal_mean_rotation",
           "mean_pose", "interpolate_poses"]
