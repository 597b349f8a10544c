"""The localizer contract every method implements, and the context it is fitted in.

Lifecycle, as the runner drives it:
    loc = factory(config)
    loc.fit(map_sequences, context)   # or loc.load(dir) from the fit cache
    loc.save(dir)                      # the fitted state, what a deployment would ship
    for each query sequence:
        loc.reset(sequence)            # forget earlier frames (sequential methods)
        for each frame: pose = loc.localize(frame.cloud)     # timed; never sees ground truth
"""

from __future__ import annotations

import abc
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from locbench.types import PointCloud, Pose, Sequence


@dataclass(frozen=True)
class Candidate:
    """One hypothesis of a retrieval-style localizer: a map entry and the pose it implies.

    pose is T_world_sensor; score is a distance (lower is better); map_index indexes the method's
    map database (one entry per map frame)."""

    pose: Pose
    score: float
    map_index: int


# Dataset metadata a fit may read: nothing that names a file, a folder or the query split.
FIT_METADATA_KEYS = ("name", "environment", "sensor", "recall_radius_m", "positive_radius_m",
                     "negative_radius_m", "frame_rate_hz")


@dataclass
class FitContext:
    """What a localizer may use while fitting, besides the map sequences.

    work_dir is private scratch space for this fit (checkpoints, logs); it is kept with the cache.
    validation holds the validation split (model selection; never the query split). metadata holds
    the dataset facts of FIT_METADATA_KEYS that the dataset declares (environment 'outdoor' or
    'indoor', sensor, recall_radius_m, frame_rate_hz, ...); it never names files or the query split,
    and nothing reachable from a FitContext leads to query poses, scans or paths.
    """

    work_dir: Path
    seed: int = 0
    validation: list[Sequence] = field(default_factory=list)
    metadata: dict[str, Any] = field(default_factory=dict)
    device: str = "auto"
    threads: int | None = None
    progress: bool = True
    logger: logging.Logger = field(default_factory=lambda: logging.getLogger("locbench"))

    @property
    def environment(self) -> str:
        """'outdoor' or 'indoor': the dataset's, else 'outdoor' (see `environment_for`)."""
        return str(self.metadata.get("environment") or "outdoor")

    def environment_for(self, map_sequences: list[Sequence]) -> str:
        """The dataset's environment; without dataset metadata (a hand-built context), the first
        map sequence's."""
        from locbench.environments import fit_environment

        return fit_environment(map_sequences, self.metadata)


class Localizer(abc.ABC):
    """A LiDAR localizer: `localize(cloud) -> Pose` (T_world_sensor in the map's world frame).

    Capability flags:
    - `sequential`: uses earlier frames of the sequence (odometry, tracking); reported apart from
      single-shot methods. A single-shot method must answer a frame the same whatever came before.
    - `trains`: fit() learns parameters (slow; cached by the runner).
    """

    sequential: ClassVar[bool] = False
    trains: ClassVar[bool] = False

    def __init__(self, config: Any):
        self.config = config

    @abc.abstractmethod
    def fit(self, map_sequences: list[Sequence], context: FitContext) -> None:
        """Build the method's state (model, database, map) from the map sequences."""

    def reset(self, sequence: Sequence) -> None:  # noqa: B027 - optional hook
        """Called before the first frame of each query sequence. The sequence is a sealed view:
        name, length, timestamps and environment; no poses, no file paths, no scans (scans come
        one at a time through localize())."""

    @abc.abstractmethod
    def localize(self, cloud: PointCloud) -> Pose:
        """Estimate T_world_sensor of one scan; raise LocalizerError when it cannot."""

    @abc.abstractmethod
    def storage_bytes(self) -> int:
        """Bytes a deployment needs for the fitted state (weights, database, map)."""

    @abc.abstractmethod
    def save(self, directory: Path) -> None:
        """Write the fitted state into an existing, empty directory."""

    @abc.abstractmethod
    def load(self, directory: Path) -> None:
        """Restore the fitted state written by save()."""

    def frame_diagnostics(self) -> dict[str, float | int | str | bool]:
        """Optional per-frame extras about the last localize() call (e.g. ICP fitness)."""
        return {}

    def last_candidates(self) -> list[Candidate]:
        """Ranked candidates behind the last localize() call, best first (retrieval methods).

        The runner uses their positions for place-recognition recall@N / recall@1%; methods
        that keep a database should return at least max(25, ceil(1% of the database)) of them."""
        return []

    def sequence_outputs(self) -> dict[str, Any]:
        """Optional per-sequence extras after the last frame (e.g. a smoothed trajectory (K,4,4))."""
        return {}
