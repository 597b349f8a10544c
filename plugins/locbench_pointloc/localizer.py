"""The locbench Localizer over pointloc: fit() trains (cached by the runner), localize() regresses.

Seeds: the training seed is config.seed + FitContext.seed. Device: FitContext.device when not
'auto', else config.device ('auto' = CUDA when present). Threads: FitContext.threads, else
config.threads. The deployed state is one file, `model.pt` (weights, config, translation
mean/std); storage_bytes() is its size.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np

from locbench.environments import ENVIRONMENTS
from locbench.errors import ConfigError, InvalidInputError, LocalizerError
from locbench.protocols import FitContext, Localizer
from locbench.types import PointCloud, Pose, Sequence, validate_points
from pointloc.config import PointLocConfig
from pointloc.data import ScanSet, sample_points
from pointloc.errors import CheckpointError, PointLocConfigError, PointLocError, PointLocInputError
from pointloc.inference import PointLocPredictor
from pointloc.train import train

MODEL_FILE = "model.pt"


def pool_size(config: PointLocConfig) -> int:
    return int(round(config.pool_factor * config.num_points))


def collect_scans(sequences: list[Sequence], pool: int, seed: int, log=None) -> ScanSet | None:
    """Frames of the sequences as random pools of at most `pool` xyz points each (bounded memory),
    with their ground-truth poses. None when there are no frames."""
    points, poses = [], []
    started = time.perf_counter()
    for s, seq in enumerate(sequences):
        seq_poses = seq.frame_poses
        for i in range(len(seq)):
            scan = seq[i].points
            rng = np.random.default_rng([seed, 11, s, i])
            points.append(scan[:, :3].astype(np.float32) if len(scan) <= pool
                          else sample_points(scan, pool, rng))
            poses.append(seq_poses[i])
    if log is not None:
        log.info("pointloc: loaded %d scans from %d sequence(s) in %.1f s", len(points),
                 len(sequences), time.perf_counter() - started)
    return ScanSet(points, np.stack(poses)) if points else None


class PointLocLocalizer(Localizer):
    """Single-shot deep pose regression: one scan in, T_world_sensor out, O(1) in the map size."""

    trains = True
    sequential = False

    def __init__(self, config):
        super().__init__(config)
        try:
            self.model_config: PointLocConfig = PointLocConfig(**config.model_dump())
        except PointLocConfigError as exc:
            raise ConfigError(str(exc)) from None
        self._predictor: PointLocPredictor | None = None
        self._model_path: Path | None = None
        self._device = self.model_config.device

    # -- fitting ---------------------------------------------------------------------------------
    def fit(self, map_sequences: list[Sequence], context: FitContext) -> None:
        environment = context.environment_for(map_sequences)
        cfg = self.model_config.model_copy(update={
            "seed": self.model_config.seed + int(context.seed),
            "progress": self.model_config.progress and context.progress,
            "threads": context.threads or self.model_config.threads,
            "environment": environment if environment in ENVIRONMENTS else self.model_config.environment,
        })
        device = context.device if context.device not in (None, "", "auto") else cfg.device
        self._device = device
        train_set = collect_scans(map_sequences, pool_size(cfg), cfg.seed, context.logger)
        if train_set is None:
            raise LocalizerError("pointloc: the map sequences hold no frames to train on")
        val_set = collect_scans(context.validation, pool_size(cfg), cfg.seed, context.logger)
        if val_set is None:
            context.logger.warning("pointloc: no validation split; keeping the last epoch")
        work_dir = Path(context.work_dir) / "pointloc"
        try:
            result = train(cfg, train_set, val_set, work_dir, device=device)
        except PointLocError as exc:
            raise LocalizerError(f"pointloc training: {exc}") from exc
        context.logger.info("pointloc: trained in %.0f s, selected epoch %d (score %s)",
                            result.seconds, result.best_epoch, result.best_score)
        self._load_model(result.model_path)

    def _load_model(self, path: Path) -> None:
        try:
            self._predictor = PointLocPredictor.from_checkpoint(path, self._device)
        except CheckpointError as exc:
            raise LocalizerError(str(exc)) from exc
        self._model_path = path

    # -- querying --------------------------------------------------------------------------------
    def localize(self, cloud: PointCloud) -> Pose:
        if self._predictor is None:
            raise LocalizerError("pointloc: localize() before fit() or load()")
        points = validate_points(cloud.points, source="pointloc query scan")
        try:
            matrix = self._predictor.predict(points)
        except PointLocInputError as exc:
            raise InvalidInputError(f"pointloc: {exc}") from exc
        if not np.all(np.isfinite(matrix)):
            raise LocalizerError("pointloc: the network produced a non-finite pose")
        return Pose.from_matrix(matrix)

    # -- state -----------------------------------------------------------------------------------
    def storage_bytes(self) -> int:
        """Bytes of model.pt: float32 weights + BatchNorm statistics + translation mean/std
        (+ the config, a few hundred bytes)."""
        if self._model_path is None:
            return 0
        return int(self._model_path.stat().st_size)

    def save(self, directory: Path) -> None:
        if self._model_path is None:
            raise LocalizerError("pointloc: nothing to save before fit()")
        target = Path(directory) / MODEL_FILE
        shutil.copyfile(self._model_path, target)
        self._model_path = target

    def load(self, directory: Path) -> None:
        self._load_model(Path(directory) / MODEL_FILE)

    def frame_diagnostics(self) -> dict[str, float | int | str | bool]:
        return {"device": str(self._predictor.device)} if self._predictor is not None else {}

    @property
    def predictor(self) -> PointLocPredictor | None:
        return self._predictor
