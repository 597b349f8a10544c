"""Small localizers for testing the contract kit: one honest, and one broken per behaviour."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from locbench.config import StrictModel
from locbench.errors import LocalizerError
from locbench.protocols import Candidate, FitContext, Localizer
from locbench.types import PointCloud, Pose, Sequence, validate_points


class NearestFrameConfig(StrictModel):
    bins: int = 16
    max_range_m: float = 25.0


def _histogram(points: np.ndarray, config: NearestFrameConfig) -> np.ndarray:
    ranges = np.linalg.norm(points[:, :3].astype(np.float64), axis=1)
    counts, _ = np.histogram(ranges, bins=config.bins, range=(0.0, config.max_range_m))
    return counts / max(1, counts.sum())


class NearestFrameLocalizer(Localizer):
    """Honest: nearest map frame by range histogram; validates input; saves everything."""

    def __init__(self, config: NearestFrameConfig | None = None):
        super().__init__(config or NearestFrameConfig())
        self.descriptors: np.ndarray | None = None
        self.poses: np.ndarray | None = None
        self._last: list[Candidate] = []

    def fit(self, map_sequences: list[Sequence], context: FitContext) -> None:
        frames = [f for seq in map_sequences for f in seq]
        self.descriptors = np.stack([_histogram(f.points, self.config) for f in frames])
        self.poses = np.stack([f.pose.matrix for f in frames])

    def _check_fitted(self) -> None:
        if self.descriptors is None:
            raise LocalizerError("not fitted")

    def _points(self, cloud: PointCloud) -> np.ndarray:
        return validate_points(cloud.points, source="query")

    def _nearest(self, points: np.ndarray) -> np.ndarray:
        distances = np.abs(self.descriptors - _histogram(points, self.config)).sum(axis=1)
        return np.argsort(distances, kind="stable")

    def localize(self, cloud: PointCloud) -> Pose:
        self._check_fitted()
        order = self._nearest(self._points(cloud))
        self._last = [Candidate(Pose(self.poses[j]), float(k), int(j)) for k, j in enumerate(order[:5])]
        return Pose(self.poses[order[0]])

    def last_candidates(self) -> list[Candidate]:
        return list(self._last)

    def storage_bytes(self) -> int:
        return 0 if self.descriptors is None else int(self.descriptors.nbytes + self.poses.nbytes)

    def save(self, directory: Path) -> None:
        np.save(Path(directory) / "descriptors.npy", self.descriptors)
        np.save(Path(directory) / "poses.npy", self.poses)
        (Path(directory) / "config.json").write_text(json.dumps(self.config.model_dump()))

    def load(self, directory: Path) -> None:
        self.descriptors = np.load(Path(directory) / "descriptors.npy")
        self.poses = np.load(Path(directory) / "poses.npy")


class ReturnsNaN(NearestFrameLocalizer):
    """Answers a NaN translation for frames whose best match is an odd map frame."""

    def localize(self, cloud: PointCloud) -> Pose:
        pose = super().localize(cloud)
        if self._nearest(self._points(cloud))[0] % 2:
            matrix = pose.matrix.copy()
            matrix[:3, 3] = np.nan
            return Pose(matrix)
        return pose


class NonDeterministic(NearestFrameLocalizer):
    """Jitters the map poses with an unseeded generator in fit()."""

    def fit(self, map_sequences: list[Sequence], context: FitContext) -> None:
        super().fit(map_sequences, context)
        self.poses = self.poses.copy()
        self.poses[:, :3, 3] += np.random.default_rng().normal(0, 0.05, (len(self.poses), 3))


class LosesStateOnSave(NearestFrameLocalizer):
    """save() forgets the descriptors; load() fills zeros, so every query matches map frame 0."""

    def save(self, directory: Path) -> None:
        np.save(Path(directory) / "poses.npy", self.poses)
        np.save(Path(directory) / "padding.npy", np.zeros_like(self.descriptors))

    def load(self, directory: Path) -> None:
        self.poses = np.load(Path(directory) / "poses.npy")
        self.descriptors = np.zeros((len(self.poses), self.config.bins))


class HistoryDependentSingleShot(NearestFrameLocalizer):
    """Claims sequential=False but shifts its answer by the number of frames since reset()."""

    def reset(self, sequence: Sequence) -> None:
        self.calls = 0

    def localize(self, cloud: PointCloud) -> Pose:
        self._check_fitted()
        best = int(self._nearest(self._points(cloud))[0])
        self.calls += 1
        return Pose(self.poses[(best + self.calls) % len(self.poses)])


class CrashesOnEmpty(NearestFrameLocalizer):
    """Skips validation: an empty cloud reaches numpy, which raises a ValueError."""

    def _points(self, cloud: PointCloud) -> np.ndarray:
        points = np.asarray(cloud.points)
        points[:, :3].min(axis=0)  # a bounding box "sanity check": ValueError on an empty array
        return points


class UndercountsStorage(NearestFrameLocalizer):
    """Reports 8 bytes however large the saved state is."""

    def storage_bytes(self) -> int:
        return 8

    def save(self, directory: Path) -> None:
        super().save(directory)
        np.save(Path(directory) / "extra.npy", np.zeros(4096))


class CrashesWhenUnfitted(NearestFrameLocalizer):
    """localize() before fit() hits None instead of raising LocalizerError."""

    def _check_fitted(self) -> None:
        pass


class ReadsGroundTruthInReset(NearestFrameLocalizer):
    """reset() peeks at the query sequence's ground-truth poses (which it is not handed)."""

    def reset(self, sequence: Sequence) -> None:
        self.first_pose = sequence.frame_poses[0]
