"""`mean-pose`: always answers the mean pose of the map frames.

Honest floor of every table: a method that does not beat it has learned nothing about the scan.
The mean rotation is the chordal L2 mean (the SVD projection of the summed rotation matrices).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from locbench.config import StrictModel
from locbench.errors import LocalizerError
from locbench.geometry import mean_pose
from locbench.protocols import FitContext, Localizer
from locbench.types import PointCloud, Pose, Sequence, validate_points


class MeanPoseConfig(StrictModel):
    """mean-pose has no parameters."""


class MeanPoseLocalizer(Localizer):
    sequential = False
    trains = False
    STATE_FILE = "mean_pose.npy"

    def __init__(self, config: MeanPoseConfig):
        super().__init__(config)
        self._pose: Pose | None = None

    def fit(self, map_sequences: list[Sequence], context: FitContext) -> None:
        poses = [s.frame_poses for s in map_sequences if s.poses is not None and len(s)]
        if not poses:
            raise LocalizerError("mean-pose needs map sequences with ground-truth poses")
        self._pose = Pose.from_matrix(mean_pose(np.concatenate(poses)))

    def localize(self, cloud: PointCloud) -> Pose:
        if self._pose is None:
            raise LocalizerError("mean-pose is not fitted: call fit() or load() first")
        validate_points(cloud.points, source="query scan")  # same input contract as every method
        return self._pose

    def storage_bytes(self) -> int:
        return 16 * 8  # one 4x4 float64 matrix

    def save(self, directory: Path) -> None:
        if self._pose is None:
            raise LocalizerError("mean-pose is not fitted: nothing to save")
        np.save(Path(directory) / self.STATE_FILE, self._pose.matrix)

    def load(self, directory: Path) -> None:
        path = Path(directory) / self.STATE_FILE
        try:
            self._pose = Pose.from_matrix(np.load(path, allow_pickle=False))
        except FileNotFoundError:
            raise LocalizerError(f"{path}: mean-pose state not found") from None
