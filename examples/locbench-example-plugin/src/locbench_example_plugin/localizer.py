"""`example-nn`: answer the pose of the map frame whose range histogram is nearest to the query's.

The descriptor is the normalised histogram of point ranges (distance from the sensor), which does
not change when the sensor turns about its position; place recognition by nearest neighbour, so
the answer is a map pose (no metric refinement). Single-shot and deterministic; nothing to train.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from pydantic import Field

from locbench.config import StrictModel
from locbench.errors import LocalizerError
from locbench.protocols import Candidate, FitContext, Localizer
from locbench.types import PointCloud, Pose, Sequence, validate_points

STATE_FILE = "example_nn.npz"
CONFIG_FILE = "config.json"


class ExampleNNConfig(StrictModel):
    bins: int = Field(32, ge=2, le=4096, description="histogram bins over [0, max_range_m]")
    max_range_m: float = Field(40.0, gt=0, description="points farther than this are ignored")
    map_stride: int = Field(1, ge=1, description="keep every n-th map frame in the database")
    candidates: int = Field(25, ge=1, description="ranked candidates kept for recall@N")


def range_histogram(points: np.ndarray, bins: int, max_range_m: float) -> np.ndarray:
    """L1-normalised histogram of point ranges in [0, max_range_m], float32 (bins,)."""
    ranges = np.linalg.norm(points[:, :3].astype(np.float64), axis=1)
    counts, _ = np.histogram(ranges, bins=bins, range=(0.0, max_range_m))
    total = counts.sum()
    return (counts / total if total else counts).astype(np.float32)


class ExampleNNLocalizer(Localizer):
    """Nearest neighbour over range histograms of the map frames; answers that frame's pose."""

    sequential = False
    trains = False

    def __init__(self, config: ExampleNNConfig):
        super().__init__(config)
        self.descriptors: np.ndarray | None = None  # (M, bins) float32
        self.poses: np.ndarray | None = None        # (M, 4, 4) float64, T_world_sensor
        self._candidates: list[Candidate] = []
        self._distance = float("nan")

    def _describe(self, points: np.ndarray) -> np.ndarray:
        return range_histogram(points, self.config.bins, self.config.max_range_m)

    def fit(self, map_sequences: list[Sequence], context: FitContext) -> None:
        descriptors, poses = [], []
        for sequence in map_sequences:
            frame_poses = sequence.frame_poses  # raises DatasetError when a map has no poses
            for i in range(0, len(sequence), self.config.map_stride):
                descriptors.append(self._describe(sequence[i].points))
                poses.append(frame_poses[i])
        if not descriptors:
            raise LocalizerError("example-nn: the map sequences hold no frames")
        self.descriptors = np.stack(descriptors)
        self.poses = np.stack(poses).astype(np.float64)

    def localize(self, cloud: PointCloud) -> Pose:
        if self.descriptors is None or self.poses is None:
            raise LocalizerError("example-nn: not fitted (call fit() or load() first)")
        points = validate_points(cloud.points, source="example-nn query")  # InvalidInputError
        distances = np.abs(self.descriptors - self._describe(points)).sum(axis=1)
        order = np.argsort(distances, kind="stable")[: self.config.candidates]
        self._candidates = [Candidate(Pose(self.poses[j]), float(distances[j]), int(j)) for j in order]
        self._distance = float(distances[order[0]])
        return self._candidates[0].pose

    def last_candidates(self) -> list[Candidate]:
        return list(self._candidates)

    def frame_diagnostics(self) -> dict[str, float]:
        return {"descriptor_distance": self._distance}

    def storage_bytes(self) -> int:
        if self.descriptors is None or self.poses is None:
            return 0
        return int(self.descriptors.nbytes + self.poses.nbytes)

    def save(self, directory: Path) -> None:
        if self.descriptors is None or self.poses is None:
            raise LocalizerError("example-nn: nothing to save, the localizer is not fitted")
        directory = Path(directory)
        np.savez(directory / STATE_FILE, descriptors=self.descriptors, poses=self.poses)
        (directory / CONFIG_FILE).write_text(json.dumps(self.config.model_dump(), indent=2))

    def load(self, directory: Path) -> None:
        directory = Path(directory)
        try:
            saved_config = json.loads((directory / CONFIG_FILE).read_text())
            with np.load(directory / STATE_FILE) as state:
                descriptors, poses = state["descriptors"], state["poses"]
        except (OSError, KeyError, ValueError) as exc:
            raise LocalizerError(f"example-nn: cannot load fitted state from {directory}: {exc}") from exc
        if saved_config["bins"] != self.config.bins or saved_config["max_range_m"] != self.config.max_range_m:
            raise LocalizerError(f"example-nn: {directory} was fitted with bins={saved_config['bins']}, "
                                 f"max_range_m={saved_config['max_range_m']}; this config differs")
        self.descriptors, self.poses = descriptors, poses
