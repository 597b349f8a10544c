"""Scan sampling, pose targets and their inverse maps (numpy; no torch needed).

Poses are T_world_sensor 4x4 matrices. Targets per scan:
- t: the translation, standardised with the training mean and std (per axis) when enabled;
- log q: arccos(w) * v / ||v|| of the unit quaternion (w, v), on the w >= 0 hemisphere, of the
  rotation relative to a reference heading Rz(yaw_ref): R_rel = Rz(yaw_ref)^T R.
The inverse maps de-standardise t, take exp(log q) = (cos |u|, sin |u| u / |u|), w >= 0, and turn
back by Rz(yaw_ref).

Why the reference heading: on the w >= 0 hemisphere log q jumps from +pi/2 to -pi/2 (in its z
part) where the heading crosses +-180 deg, and a regressor cannot follow a jump. A vehicle's
headings cluster (a street grid: four of them), so yaw_ref puts the jump where the fewest training
headings lie; the choice is stored with the translation mean and std.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from pointloc.errors import PointLocInputError

MIN_TRANSLATION_STD_M = 1e-3  # floor on the per-axis std, so a flat axis (e.g. z) is not blown up
# ... and a floor relative to the widest axis: a vehicle's or a handheld sensor's height varies by
# centimetres, and standardised to unit variance that jitter would weigh in the loss as much as
# the metres of x and y (a third of the translation gradient spent on noise).
MIN_TRANSLATION_STD_FRACTION = 0.1


def scan_seed(points: np.ndarray) -> int:
    """A 64-bit seed from a scan's contents: the same scan is always sampled the same way."""
    data = np.ascontiguousarray(points[:, :3], dtype=np.float32)
    return int.from_bytes(hashlib.blake2b(data.tobytes(), digest_size=8).digest(), "little")


def sample_points(points: np.ndarray, num_points: int, rng: np.random.Generator) -> np.ndarray:
    """Random subset of a scan's xyz: points [M, 3|4] -> [num_points, 3] float32.

    Without replacement when M >= num_points; otherwise every point plus random repeats.
    """
    if points.ndim != 2 or points.shape[0] == 0 or points.shape[1] < 3:
        raise PointLocInputError(f"a scan must be a non-empty [M, 3+] array, got {points.shape}")
    xyz = np.asarray(points[:, :3], dtype=np.float32)
    if not np.isfinite(xyz).all():
        raise PointLocInputError("the scan has non-finite coordinates")
    count = xyz.shape[0]
    if count >= num_points:
        index = rng.choice(count, num_points, replace=False)
    else:
        index = np.concatenate([rng.permutation(count), rng.integers(0, count, num_points - count)])
    return xyz[index]


def inference_sample(points: np.ndarray, num_points: int) -> np.ndarray:
    """The sampling used at query time (and for validation): seeded by the scan's contents."""
    return sample_points(points, num_points, np.random.default_rng(scan_seed(points)))


def rotations_to_log_quaternions(rotations: np.ndarray) -> np.ndarray:
    """[M, 3, 3] rotations -> [M, 3] log-quaternions on the w >= 0 hemisphere."""
    quat_xyzw = Rotation.from_matrix(np.asarray(rotations, dtype=np.float64)).as_quat()
    w, v = quat_xyzw[:, 3], quat_xyzw[:, :3]
    flip = w < 0
    w = np.where(flip, -w, w)
    v = np.where(flip[:, None], -v, v)
    v_norm = np.linalg.norm(v, axis=1, keepdims=True)
    angle = np.arccos(np.clip(w, -1.0, 1.0))[:, None]
    return np.where(v_norm > 1e-12, angle * v / np.maximum(v_norm, 1e-12), 0.0)


def log_quaternions_to_quaternions(log_q: np.ndarray) -> np.ndarray:
    """[M, 3] log-quaternions -> [M, 4] unit quaternions (w, x, y, z) with w >= 0."""
    u = np.asarray(log_q, dtype=np.float64)
    angle = np.linalg.norm(u, axis=1, keepdims=True)
    q = np.concatenate([np.cos(angle), np.sin(angle) * u / np.maximum(angle, 1e-12)], axis=1)
    q[angle[:, 0] < 1e-12] = [1.0, 0.0, 0.0, 0.0]
    return np.where(q[:, :1] < 0, -q, q)


def quaternions_to_rotations(q_wxyz: np.ndarray) -> np.ndarray:
    q = np.asarray(q_wxyz, dtype=np.float64)
    return Rotation.from_quat(np.concatenate([q[:, 1:], q[:, :1]], axis=1)).as_matrix()


def headings(rotations: np.ndarray) -> np.ndarray:
    """Heading (yaw of the sensor x axis in the world xy plane), radians: [M, 3, 3] -> [M]."""
    r = np.asarray(rotations, dtype=np.float64)
    return np.arctan2(r[:, 1, 0], r[:, 0, 0])


def reference_heading(rotations: np.ndarray, window_deg: float = 15.0) -> float:
    """yaw_ref (rad) that puts relative heading +-180 deg where the fewest headings of
    `rotations` [M, 3, 3] lie within +-window_deg (ties: farthest from any heading), on a
    1-degree grid."""
    yaw = headings(rotations)
    if len(yaw) == 0:
        return 0.0
    cuts = np.radians(np.arange(-180.0, 180.0, 1.0))
    apart = np.abs(np.angle(np.exp(1j * (cuts[:, None] - yaw[None, :]))))  # [360, M], in [0, pi]
    crowd = (apart <= np.radians(window_deg)).sum(axis=1)
    clearance = apart.min(axis=1)
    best = np.lexsort((-clearance, crowd))[0]
    return float(np.angle(np.exp(1j * (cuts[best] + np.pi))))


def yaw_matrix(yaw: float) -> np.ndarray:
    """Rz(yaw): the 3x3 rotation about z by `yaw` radians (counter-clockwise seen from above)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class PoseNormalizer:
    """Maps poses to network targets and back. t_mean, t_std: (3,) metres; yaw_ref: radians
    (rotations are regressed relative to Rz(yaw_ref), see the module docstring)."""

    t_mean: np.ndarray
    t_std: np.ndarray
    yaw_ref: float = 0.0

    @classmethod
    def fit(cls, poses: np.ndarray, standardize: bool = True) -> PoseNormalizer:
        """From training poses [M, 4, 4]; translation identity map (mean 0, std 1) when not
        standardising."""
        p = np.asarray(poses, dtype=np.float64)
        yaw_ref = reference_heading(p[:, :3, :3])
        if not standardize:
            return cls(np.zeros(3), np.ones(3), yaw_ref)
        t = p[:, :3, 3]
        std = t.std(axis=0)
        floor = max(MIN_TRANSLATION_STD_M, MIN_TRANSLATION_STD_FRACTION * float(std.max()))
        return cls(t.mean(axis=0), np.maximum(std, floor), yaw_ref)

    def encode(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """poses [M, 4, 4] -> (t targets [M, 3], log q targets [M, 3]) float32."""
        p = np.asarray(poses, dtype=np.float64)
        t = (p[:, :3, 3] - self.t_mean) / self.t_std
        relative = yaw_matrix(self.yaw_ref).T @ p[:, :3, :3]
        return t.astype(np.float32), rotations_to_log_quaternions(relative).astype(np.float32)

    def decode(self, t_out: np.ndarray, log_q_out: np.ndarray) -> np.ndarray:
        """Network outputs [M, 3], [M, 3] -> poses [M, 4, 4] float64 (T_world_sensor)."""
        t = np.asarray(t_out, dtype=np.float64) * self.t_std + self.t_mean
        relative = quaternions_to_rotations(log_quaternions_to_quaternions(log_q_out))
        poses = np.tile(np.eye(4), (len(t), 1, 1))
        poses[:, :3, :3] = yaw_matrix(self.yaw_ref) @ relative
        poses[:, :3, 3] = t
        return poses

    def to_dict(self) -> dict[str, list[float] | float]:
        return {"t_mean": [float(x) for x in self.t_mean], "t_std": [float(x) for x in self.t_std],
                "yaw_ref": float(self.yaw_ref)}

    @classmethod
    def from_dict(cls, data: dict) -> PoseNormalizer:
        return cls(np.asarray(data["t_mean"], dtype=np.float64),
                   np.asarray(data["t_std"], dtype=np.float64), float(data.get("yaw_ref", 0.0)))


def pose_errors(estimated: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Translation error (m) and rotation error (deg) per pose: [M, 4, 4] x2 -> [M], [M]."""
    e, g = np.asarray(estimated), np.asarray(truth)
    t_err = np.linalg.norm(e[:, :3, 3] - g[:, :3, 3], axis=1)
    relative = np.einsum("mji,mjk->mik", e[:, :3, :3], g[:, :3, :3])
    cos = np.clip((np.trace(relative, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    return t_err, np.degrees(np.arccos(cos))


@dataclass
class ScanSet:
    """Scans for training or validation: per-scan xyz pools [P_i, 3] float32 and poses [M, 4, 4]."""

    points: list[np.ndarray]
    poses: np.ndarray

    def __post_init__(self) -> None:
        self.poses = np.asarray(self.poses, dtype=np.float64)
        if len(self.points) != len(self.poses):
            raise PointLocInputError(f"{len(self.points)} scans for {len(self.poses)} poses")
        if len(self.points) == 0:
            raise PointLocInputError("no scans")

    def __len__(self) -> int:
        return len(self.points)

    def save_npz(self, path) -> None:
        """Write as npz: points [M, P, 3] (pools resampled to the largest P), poses [M, 4, 4]."""
        size = max(p.shape[0] for p in self.points)
        rng = np.random.default_rng(0)
        stacked = np.stack([p if p.shape[0] == size else sample_points(p, size, rng)
                            for p in self.points])
        np.savez(path, points=stacked.astype(np.float32), poses=self.poses)

    @classmethod
    def load_npz(cls, path) -> ScanSet:
        with np.load(path, allow_pickle=False) as data:
            return cls(list(data["points"]), data["poses"])
