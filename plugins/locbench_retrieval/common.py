"""Helpers shared by the retrieval localizers: candidate counts, pose combination, yaw rotations."""

from __future__ import annotations

import math

import numpy as np

from locbench.environments import place_radii
from locbench.geometry import mean_quaternion, quaternion_to_rotation
# kept for plugins written against 0.1 (the implementation lives in locbench.geometry):
from locbench.geometry import yaw_rotation as yaw_rotation
from locbench.protocols import Candidate, Localizer
from locbench.types import PointCloud, Pose

# The runner's place-recognition recall needs recall@1% and recall@N (N up to 25) candidates.
MIN_RECALL_CANDIDATES = 25


def required_candidate_count(database_size: int) -> int:
    """How many ranked candidates a query must return: max(25, ceil(1 % of the database)),
    never more than the database holds."""
    return int(min(database_size, max(MIN_RECALL_CANDIDATES, math.ceil(0.01 * database_size))))


def combine_candidate_poses(candidates: list[Candidate], k: int, epsilon: float = 1e-6) -> Pose:
    """Weighted mean of the top-k candidates' poses, weights 1 / (score + epsilon).

    Translation: weighted mean (metres, world frame). Rotation: weighted mean of quaternions
    sign-aligned with the best one, renormalised (`mean_quaternion`; fine for nearby rotations).
    With k = 1 this is the best candidate's pose."""
    top = candidates[:max(1, k)]
    if len(top) == 1:
        return top[0].pose
    weights = np.array([1.0 / (max(c.score, 0.0) + epsilon) for c in top])
    weights /= weights.sum()
    translation = sum(w * c.pose.translation for w, c in zip(weights, top))
    rotation = quaternion_to_rotation(mean_quaternion(np.array([c.pose.quaternion for c in top]), weights))
    return Pose.from_rotation_translation(rotation, translation)


__all__ = ["MIN_RECALL_CANDIDATES", "required_candidate_count", "yaw_rotation",
           "combine_candidate_poses"]


OUTDOOR_MAX_RANGE_M = 80.0  # Scan Context's published range; PointNetVLAD's crop is similar


def estimate_max_range(map_sequences: list, environment: str, *, percentile: float = 99.0,
                       frames_per_sequence: int = 5) -> float:
    """A descriptor's radius (m): 80 m outdoors; indoors the given percentile of the horizontal
    range of points in a few evenly spaced map scans (a room's size, not the sensor's reach)."""
    if environment != "indoor":
        return OUTDOOR_MAX_RANGE_M
    ranges = []
    for seq in map_sequences:
        for i in np.linspace(0, len(seq) - 1, min(len(seq), frames_per_sequence)).astype(int):
            xyz = seq[int(i)].points[:, :3]
            ranges.append(np.hypot(xyz[:, 0], xyz[:, 1]))
    if not ranges:
        return OUTDOOR_MAX_RANGE_M
    return float(max(np.percentile(np.concatenate(ranges), percentile), 1e-3))


def dataset_radii(context, environment: str) -> tuple[float, float, float]:
    """(positive, negative, recall) radii in metres from the fit context's metadata (`place_radii`):
    its metadata's when it has them, else 10 / 25 / 25 m outdoors, 0.4 / 1 / 1 m indoors."""
    return place_radii(getattr(context, "metadata", None) or {}, environment)


class RetrievalLocalizer(Localizer):
    """What both retrieval methods share: localize() answers from the ranked `candidates(cloud)`
    (top-1 pose, or the distance-weighted top-k), keeps them for place-recognition recall, and
    exposes the last call's timing split (descriptor vs search) as frame diagnostics."""

    def __init__(self, config):
        super().__init__(config)
        self._last_candidates: list[Candidate] = []
        self._last_diagnostics: dict[str, float | int | str | bool] = {}

    def candidates(self, cloud: PointCloud, k: int | None = None) -> list[Candidate]:
        raise NotImplementedError

    def localize(self, cloud: PointCloud) -> Pose:
        self._last_candidates = []
        found = self.candidates(cloud)
        self._last_candidates = found
        if self.config.pose_from == "weighted_topk":
            return combine_candidate_poses(found, self.config.combine_k)
        return found[0].pose

    def last_candidates(self) -> list[Candidate]:
        return list(self._last_candidates)

    def frame_diagnostics(self) -> dict[str, float | int | str | bool]:
        return dict(self._last_diagnostics)
