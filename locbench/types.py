"""Core value types: SE(3) poses, point clouds, frames, sequences and datasets (numpy only).

Conventions (kept stable across the project; rotation and quaternion maths is in locbench.geometry):
- A `Pose` is T_world_sensor: a 4x4 float64 matrix mapping sensor-frame points into the world.
- Quaternions are w-first (w, x, y, z) on the w >= 0 hemisphere.
- Points are float32 arrays of shape (N, 3) or (N, 4) (x, y, z[, intensity]) in metres, sensor frame.
- Per-point times (optional) are float64 (N,) seconds relative to the scan's timestamp (a point
  measured at `timestamp + point_times[i]`); None when the data has none.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Callable, Iterator, Literal, Mapping

import numpy as np

from locbench.errors import DatasetError, InvalidInputError, PoseError
from locbench.geometry import se3
# kept for plugins written against 0.1 (the implementations live in locbench.geometry):
from locbench.geometry import quaternion_exp as quaternion_exp
from locbench.geometry import quaternion_log as quaternion_log
from locbench.geometry import quaternion_to_rotation as quaternion_to_rotation
from locbench.geometry import rotation_to_quaternion as rotation_to_quaternion

ORTHONORMAL_TOLERANCE = 1e-4  # max |R^T R - I| accepted; pose files carry about 6-9 digits


def _as_matrix(matrix: np.ndarray) -> np.ndarray:
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape == (3, 4):
        m = np.vstack([m, [0.0, 0.0, 0.0, 1.0]])
    if m.shape != (4, 4):
        raise PoseError(f"a pose must be a 4x4 (or 3x4) matrix, got shape {m.shape}")
    return m


def rotation_problem(rotation: np.ndarray, tolerance: float = ORTHONORMAL_TOLERANCE) -> str | None:
    """Say what is wrong with a 3x3 rotation matrix, or None when it is a proper rotation."""
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape != (3, 3):
        return f"rotation must be 3x3, got {r.shape}"
    if not np.isfinite(r).all():
        return "rotation has non-finite entries"
    # Plain Python on 9 numbers: numpy's per-call overhead (np.cross, np.linalg.det) is ~100 us,
    # and this check runs on every localized frame.
    cols = list(zip(*r.tolist()))
    deviation = max(abs(sum(x * y for x, y in zip(cols[i], cols[j])) - (1.0 if i == j else 0.0))
                    for i in range(3) for j in range(i, 3))
    if deviation > tolerance:
        return f"rotation is not orthonormal (max |R^T R - I| = {deviation:.2e} > {tolerance:.0e})"
    (a, b, c), (d, e, f), (g, h, i) = r.tolist()
    if a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) < 0:
        return "rotation is a reflection (det R < 0)"
    return None


def pose_problem(matrix: np.ndarray, tolerance: float = ORTHONORMAL_TOLERANCE) -> str | None:
    """Say what is wrong with a 4x4 pose matrix, or None when it is a valid SE(3) transform.

    Runs once per localized frame, so it stays cheap (a few microseconds)."""
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape != (4, 4):
        return f"pose must be 4x4, got {m.shape}"
    if not np.isfinite(m).all():
        return "pose has non-finite entries"
    last = m[3].tolist()
    if max(abs(x - y) for x, y in zip(last, (0.0, 0.0, 0.0, 1.0))) > 1e-9:
        return f"pose's last row is {last}, not [0, 0, 0, 1]"
    return rotation_problem(m[:3, :3], tolerance)


@dataclass(frozen=True, eq=False)
class Pose:
    """A rigid transform in SE(3), stored as a 4x4 float64 matrix (T_world_sensor by convention)."""

    matrix: np.ndarray

    def __post_init__(self) -> None:
        m = _as_matrix(self.matrix).copy()
        m.setflags(write=False)
        object.__setattr__(self, "matrix", m)

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def identity(cls) -> Pose:
        return cls(np.eye(4))

    @classmethod
    def from_matrix(cls, matrix: np.ndarray, *, validate: bool = True,
                    tolerance: float = ORTHONORMAL_TOLERANCE) -> Pose:
        """From a 4x4 or 3x4 matrix; raises PoseError unless it is a valid SE(3) transform."""
        m = _as_matrix(matrix)
        if validate:
            problem = pose_problem(m, tolerance)
            if problem:
                raise PoseError(problem)
        return cls(m)

    @classmethod
    def from_rotation_translation(cls, rotation: np.ndarray, translation: np.ndarray) -> Pose:
        return cls.from_matrix(se3(rotation, translation))

    @classmethod
    def from_quaternion(cls, q_wxyz: np.ndarray, translation: np.ndarray) -> Pose:
        return cls.from_rotation_translation(quaternion_to_rotation(q_wxyz), translation)

    @classmethod
    def from_log_quaternion(cls, log_q: np.ndarray, translation: np.ndarray) -> Pose:
        return cls.from_quaternion(quaternion_exp(log_q), translation)

    # -- views --------------------------------------------------------------------------------
    @property
    def rotation(self) -> np.ndarray:
        return self.matrix[:3, :3].copy()

    @property
    def translation(self) -> np.ndarray:
        return self.matrix[:3, 3].copy()

    @property
    def quaternion(self) -> np.ndarray:
        """(w, x, y, z) with w >= 0."""
        return rotation_to_quaternion(self.matrix[:3, :3])

    @property
    def log_quaternion(self) -> np.ndarray:
        return quaternion_log(self.quaternion)

    # -- algebra ------------------------------------------------------------------------------
    def compose(self, other: Pose) -> Pose:
        """self * other (apply `other` first, then `self`)."""
        return Pose(self.matrix @ other.matrix)

    def __matmul__(self, other: Pose) -> Pose:
        return self.compose(other)

    def inverse(self) -> Pose:
        r = self.matrix[:3, :3]
        m = np.eye(4)
        m[:3, :3] = r.T
        m[:3, 3] = -r.T @ self.matrix[:3, 3]
        return Pose(m)

    def transform_points(self, points: np.ndarray) -> np.ndarray:
        """Map (N, 3) points from this pose's source frame into its target frame."""
        p = np.asarray(points)[:, :3]
        return p @ self.matrix[:3, :3].T + self.matrix[:3, 3]

    def problem(self) -> str | None:
        return pose_problem(self.matrix)

    def __repr__(self) -> str:
        t = np.round(self.translation, 3).tolist()
        return f"Pose(t={t}, q={np.round(self.quaternion, 4).tolist()})"


def validate_points(points: np.ndarray, *, source: str = "point cloud",
                    max_abs_coordinate: float = 1e5) -> np.ndarray:
    """Return points as C-contiguous float32 (N, 3|4), or raise InvalidInputError saying why.

    max_abs_coordinate (m) rejects absurd values such as 1e12 m that come from corrupt files.
    """
    if not isinstance(points, np.ndarray):
        raise InvalidInputError(f"{source}: points must be a numpy array, got {type(points).__name__}")
    if points.ndim != 2 or points.shape[1] not in (3, 4):
        raise InvalidInputError(f"{source}: points must have shape (N, 3) or (N, 4), got {points.shape}")
    if not (np.issubdtype(points.dtype, np.floating) or np.issubdtype(points.dtype, np.integer)):
        raise InvalidInputError(f"{source}: points must be numeric, got dtype {points.dtype}")
    if points.shape[0] == 0:
        raise InvalidInputError(f"{source}: the scan is empty (0 points)")
    xyz = points[:, :3]
    finite = np.isfinite(xyz)
    if not finite.all():
        bad = int((~finite.all(axis=1)).sum())
        raise InvalidInputError(f"{source}: {bad} of {len(points)} points have NaN or inf coordinates")
    peak = float(np.max(np.abs(xyz)))
    if peak > max_abs_coordinate:
        raise InvalidInputError(
            f"{source}: absurd coordinate {peak:.3g} m (limit {max_abs_coordinate:.0g} m); "
            "is the file corrupt or in the wrong units?")
    return np.ascontiguousarray(points, dtype=np.float32)


def validate_point_times(times: np.ndarray | None, count: int, *, source: str = "point cloud") -> np.ndarray | None:
    """Per-point times as float64 (N,) seconds relative to the scan stamp, or None; raises
    InvalidInputError when they are not N finite numbers."""
    if times is None:
        return None
    t = np.asarray(times)
    if t.shape != (count,) or not (np.issubdtype(t.dtype, np.floating) or np.issubdtype(t.dtype, np.integer)):
        raise InvalidInputError(f"{source}: per-point times must be {count} numbers (shape ({count},)), "
                                f"got shape {t.shape} dtype {t.dtype}")
    t = t.astype(np.float64, copy=False)
    if not np.isfinite(t).all():
        raise InvalidInputError(f"{source}: {int((~np.isfinite(t)).sum())} per-point times are NaN or inf")
    return t


def split_loaded(raw: np.ndarray | tuple[np.ndarray, np.ndarray | None]) -> tuple[np.ndarray, np.ndarray | None]:
    """(points, point_times or None) of what a Sequence's `load_points` returned."""
    return raw if isinstance(raw, tuple) else (raw, None)


@dataclass(frozen=True, eq=False)
class PointCloud:
    """One LiDAR scan as a localizer sees it: points (N, 3|4) float32 in the sensor frame, metres,
    the scan's timestamp in seconds and, when the data has them, per-point times (N,) float64 in
    seconds relative to `timestamp` (for deskewing). It never carries the ground-truth pose."""

    points: np.ndarray
    timestamp: float = 0.0
    point_times: np.ndarray | None = None

    @property
    def xyz(self) -> np.ndarray:
        return self.points[:, :3]

    def __len__(self) -> int:
        return int(self.points.shape[0])


@dataclass(frozen=True, eq=False)
class Frame:
    """A scan of a sequence with its ground truth: `pose` is T_world_sensor (None when unknown)."""

    points: np.ndarray
    timestamp: float
    pose: Pose | None
    index: int
    source: str = ""
    point_times: np.ndarray | None = None  # (N,) s relative to `timestamp`, when the data has them

    @property
    def cloud(self) -> PointCloud:
        return PointCloud(self.points, self.timestamp, self.point_times)


Environment = Literal["outdoor", "indoor"]


@dataclass
class Sequence:
    """An ordered run of scans with lazily loaded frames.

    `poses` (M, 4, 4) holds ground-truth T_world_sensor per frame and `timestamps` (M,) seconds;
    both are small and loaded eagerly. Points are read only when a frame is indexed:
    `load_points(j)` returns the points (N, 3|4), or a tuple (points, point_times (N,) | None)
    when the format carries per-point times (seconds relative to the scan stamp).
    """

    name: str
    poses: np.ndarray | None
    timestamps: np.ndarray
    load_points: Callable[[int], np.ndarray | tuple[np.ndarray, np.ndarray | None]]
    metadata: dict = field(default_factory=dict)
    sources: list[str] | None = None  # per-frame file path (for messages), when there is one
    indices: np.ndarray | None = None  # frame subset of a parent sequence (views)

    def __post_init__(self) -> None:
        self.timestamps = np.asarray(self.timestamps, dtype=np.float64)
        steps = np.diff(self.timestamps)
        if len(steps) and not (steps > 0).all():
            k = int(np.argmax(~(steps > 0))) + 1
            where = f" ({self.sources[k]})" if self.sources is not None and k < len(self.sources) else ""
            raise DatasetError(f"sequence {self.name!r}: frame {k}{where} has timestamp "
                               f"{float(self.timestamps[k])!r}, not after frame {k - 1}'s "
                               f"{float(self.timestamps[k - 1])!r}: duplicated or "
                               "out-of-order scans")
        if self.poses is not None:
            self.poses = np.asarray(self.poses, dtype=np.float64)
            if self.poses.shape[1:] != (4, 4) or len(self.poses) != len(self.timestamps):
                raise DatasetError(
                    f"sequence {self.name!r}: {len(self.poses)} poses for {len(self.timestamps)} scans")
        if self.indices is None:
            self.indices = np.arange(len(self.timestamps))

    def __len__(self) -> int:
        return int(len(self.indices))

    def source(self, i: int) -> str:
        j = int(self.indices[i])
        if self.sources is not None:
            return self.sources[j]
        return f"sequence {self.name!r}"

    def __getitem__(self, i: int) -> Frame:
        if not -len(self) <= i < len(self):
            raise IndexError(f"sequence {self.name!r} has {len(self)} frames, asked for {i}")
        i = i % len(self)
        j = int(self.indices[i])
        raw = self.load_points(j)
        raw, times = split_loaded(raw)
        where = f"{self.source(i)} (sequence {self.name!r}, frame {j})"
        points = validate_points(raw, source=where)
        times = validate_point_times(times, len(points), source=where)
        pose = Pose(self.poses[j]) if self.poses is not None else None
        return Frame(points, float(self.timestamps[j]), pose, j, self.source(i), times)

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self[i]

    @property
    def frame_poses(self) -> np.ndarray:
        """Ground-truth poses of this sequence's frames (K, 4, 4); raises when there are none."""
        if self.poses is None:
            raise DatasetError(f"sequence {self.name!r} has no ground-truth poses")
        return self.poses[self.indices]

    @property
    def frame_timestamps(self) -> np.ndarray:
        return self.timestamps[self.indices]

    @property
    def environment(self) -> Environment:
        return self.metadata.get("environment", "outdoor")

    def subset(self, indices: np.ndarray, name: str | None = None) -> Sequence:
        """A view on some of this sequence's frames (loaded lazily as well)."""
        return Sequence(name or self.name, self.poses, self.timestamps, self.load_points,
                        dict(self.metadata), self.sources, self.indices[np.asarray(indices, dtype=int)])

    def fingerprint(self) -> str:
        """Content hash of names, frame selection, timestamps and poses (not the points: cheap)."""
        h = hashlib.sha256(self.name.encode())
        h.update(np.ascontiguousarray(self.indices).tobytes())
        h.update(np.ascontiguousarray(self.frame_timestamps).tobytes())
        if self.poses is not None:
            h.update(np.ascontiguousarray(np.round(self.frame_poses, 9)).tobytes())
        h.update(repr(sorted((k, str(v)) for k, v in self.metadata.items())).encode())
        return h.hexdigest()[:16]


@dataclass(frozen=True)
class Splits:
    """Sequence names of each role: map (training), validation, query (test)."""

    map: tuple[str, ...]
    validation: tuple[str, ...] = ()
    query: tuple[str, ...] = ()


@dataclass
class Dataset:
    """Named sequences with splits. `metadata` holds e.g. environment ('outdoor'/'indoor'),
    sensor, generator parameters; `recall_radius_m` scales place-recognition thresholds."""

    name: str
    sequences: Mapping[str, Sequence]
    splits: Splits
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for role in ("map", "validation", "query"):
            for seq_name in getattr(self.splits, role):
                if seq_name not in self.sequences:
                    raise DatasetError(
                        f"dataset {self.name!r}: {role} split names unknown sequence {seq_name!r}; "
                        f"sequences: {', '.join(sorted(self.sequences))}")
        if not self.splits.map:
            raise DatasetError(f"dataset {self.name!r}: the map split is empty")

    def split(self, role: Literal["map", "validation", "query"]) -> list[Sequence]:
        return [self.sequences[n] for n in getattr(self.splits, role)]

    @property
    def environment(self) -> Environment:
        return self.metadata.get("environment", "outdoor")

    def fingerprint(self, roles: tuple[str, ...] = ("map", "validation")) -> str:
        """Hash of the sequences in the given roles (what a fit depends on)."""
        h = hashlib.sha256(self.name.encode())
        for role in roles:
            h.update(role.encode())
            for seq in self.split(role):  # type: ignore[arg-type]
                h.update(seq.fingerprint().encode())
        return h.hexdigest()[:16]
