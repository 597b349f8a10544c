"""Point-cloud preprocessing as composable, recorded steps (pure numpy).

    pipeline = Pipeline([RangeCrop(max_m=80), DropNonFinite(), VoxelDownsample(0.1),
                         RandomSample(4096)])
    points = pipeline(points, rng)     # (N, 3|4) float32 in -> (M, 3|4) float32 out
    pipeline.describe()                # [{"step": "range_crop", "min_m": 0.0, "max_m": 80.0}, ...]

Every function keeps the columns it is given (xyz or xyz + intensity) and works in the sensor
frame; ranges are Euclidean distances from the sensor origin in metres.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, ClassVar, Iterable

import numpy as np

from locbench.errors import InvalidInputError


def drop_non_finite(points: np.ndarray) -> np.ndarray:
    """Rows whose x, y, z are all finite."""
    return points[np.isfinite(points[:, :3]).all(axis=1)]


def range_crop(points: np.ndarray, min_m: float = 0.0, max_m: float = np.inf) -> np.ndarray:
    """Rows with min_m <= ||xyz|| <= max_m (m)."""
    r = np.linalg.norm(points[:, :3], axis=1)
    return points[(r >= min_m) & (r <= max_m)]


def voxel_downsample(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """One point per occupied voxel of edge voxel_m (m): the mean of the voxel's rows (all columns),
    voxels in lexicographic order of their integer coordinates (deterministic)."""
    if voxel_m <= 0:
        raise InvalidInputError(f"voxel size must be positive, got {voxel_m}")
    if len(points) == 0:
        return points
    keys = np.floor(points[:, :3] / voxel_m).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((len(counts), points.shape[1]), dtype=np.float64)
    np.add.at(sums, inverse, points)
    return (sums / counts[:, None]).astype(points.dtype)


def random_sample(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Exactly n rows drawn at random: without replacement when there are at least n points,
    with replacement (all points kept once, the rest drawn) only when there are fewer."""
    if len(points) == 0:
        raise InvalidInputError("cannot sample from an empty point cloud")
    if len(points) >= n:
        idx = rng.choice(len(points), size=n, replace=False)
    else:
        idx = np.concatenate([rng.permutation(len(points)), rng.choice(len(points), n - len(points))])
    return points[idx]


def farthest_point_sample(points: np.ndarray, n: int, rng: np.random.Generator | None = None) -> np.ndarray:
    """n rows by farthest point sampling on xyz (O(N n) numpy; start at a random row, or row 0
    without rng). Falls back to random_sample with replacement when there are fewer than n."""
    if len(points) <= n:
        return random_sample(points, n, rng or np.random.default_rng(0))
    xyz = points[:, :3].astype(np.float64)
    chosen = np.empty(n, dtype=np.int64)
    chosen[0] = int(rng.integers(len(points))) if rng is not None else 0
    dist = np.sum((xyz - xyz[chosen[0]]) ** 2, axis=1)
    for i in range(1, n):
        chosen[i] = int(np.argmax(dist))
        dist = np.minimum(dist, np.sum((xyz - xyz[chosen[i]]) ** 2, axis=1))
    return points[chosen]


@dataclass(frozen=True)
class Step:
    name: ClassVar[str] = "step"

    def __call__(self, points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        return {"step": self.name, **asdict(self)}


@dataclass(frozen=True)
class DropNonFinite(Step):
    name: ClassVar[str] = "drop_non_finite"

    def __call__(self, points, rng):
        return drop_non_finite(points)


@dataclass(frozen=True)
class RangeCrop(Step):
    min_m: float = 0.0
    max_m: float = float("inf")
    name: ClassVar[str] = "range_crop"

    def __call__(self, points, rng):
        return range_crop(points, self.min_m, self.max_m)


@dataclass(frozen=True)
class VoxelDownsample(Step):
    voxel_m: float = 0.1
    name: ClassVar[str] = "voxel_downsample"

    def __call__(self, points, rng):
        return voxel_downsample(points, self.voxel_m)


@dataclass(frozen=True)
class RandomSample(Step):
    n: int = 4096
    name: ClassVar[str] = "random_sample"

    def __call__(self, points, rng):
        return random_sample(points, self.n, rng)


@dataclass(frozen=True)
class FarthestPointSample(Step):
    n: int = 4096
    name: ClassVar[str] = "farthest_point_sample"

    def __call__(self, points, rng):
        return farthest_point_sample(points, self.n, rng)


STEPS = {cls.name: cls for cls in (DropNonFinite, RangeCrop, VoxelDownsample, RandomSample,
                                    FarthestPointSample)}


class Pipeline:
    """Steps applied in order; `describe()` is what a method records in its results."""

    def __init__(self, steps: Iterable[Step]):
        self.steps = list(steps)

    def __call__(self, points: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        rng = rng if rng is not None else np.random.default_rng(0)
        out = np.asarray(points)
        for step in self.steps:
            out = step(out, rng)
            if len(out) == 0:
                raise InvalidInputError(f"no points left after preprocessing step {step.name!r}")
        return np.ascontiguousarray(out, dtype=np.float32)

    def describe(self) -> list[dict[str, Any]]:
        return [s.describe() for s in self.steps]

    @classmethod
    def from_description(cls, description: list[dict[str, Any]]) -> Pipeline:
        """Rebuild a pipeline from describe() output (e.g. read back from results or a config)."""
        steps = []
        for item in description:
            item = dict(item)
            kind = item.pop("step", None)
            if kind not in STEPS:
                raise InvalidInputError(f"unknown preprocessing step {kind!r}; steps: {', '.join(STEPS)}")
            steps.append(STEPS[kind](**item))
        return cls(steps)
