"""The locbench Localizer over the scene-coordinate network: fit() trains (cached by the runner),
localize() projects, predicts world xyz per BEV cell and solves the pose by weighted RANSAC.

Seeds: the training seed is config.seed + FitContext.seed. Device: FitContext.device when not
'auto', else config.device ('auto' = CUDA when present). Threads: FitContext.threads, else
config.threads. 'auto' fields resolve from FitContext.environment_for(map sequences). The deployed state is one
file, `model.pt` (weights, resolved config, normaliser); storage_bytes() is its size: no map.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import torch

from locbench.errors import LocalizerError
from locbench.protocols import FitContext, Localizer
from locbench.types import PointCloud, Pose, Sequence, validate_points
from locbench_scr.config import ScrConfig
from locbench_scr.train import MODEL_FILE, ScrPredictor, ScrTrainingError, train
from pointloc.data import sample_points
from pointloc.errors import CheckpointError
from pointloc.inference import resolve_device


def collect_scans(sequences: list[Sequence], pool: int, seed: int) -> tuple[list[np.ndarray], np.ndarray]:
    """Frames as random pools of at most `pool` sensor-frame xyz points [P, 3] float32 (bounded
    memory), and their T_world_sensor [M, 4, 4]."""
    points, poses = [], []
    for s, seq in enumerate(sequences):
        seq_poses = seq.frame_poses
        for i in range(len(seq)):
            scan = seq[i].points
            rng = np.random.default_rng([seed, 23, s, i])
            points.append(scan[:, :3].astype(np.float32) if len(scan) <= pool
                          else sample_points(scan, pool, rng))
            poses.append(seq_poses[i])
    return points, (np.stack(poses) if poses else np.zeros((0, 4, 4)))


class ScrLocalizer(Localizer):
    """Single-shot scene-coordinate regression: one scan in, T_world_sensor out, O(1) in the map."""

    trains = True
    sequential = False

    def __init__(self, config: ScrConfig):
        super().__init__(config)
        self._predictor: ScrPredictor | None = None
        self._model_path: Path | None = None
        self._device = config.device
        self._last: dict[str, float | int | str | bool] = {}

    def fit(self, map_sequences: list[Sequence], context: FitContext) -> None:
        cfg = ScrConfig(**self.config.model_dump()).resolve_environment(context.environment_for(map_sequences))
        cfg = cfg.model_copy(update={"seed": cfg.seed + int(context.seed),
                                     "progress": cfg.progress and context.progress,
                                     "threads": context.threads or cfg.threads})
        self._device = context.device if context.device not in (None, "", "auto") else cfg.device
        if cfg.threads:
            torch.set_num_threads(int(cfg.threads))
        started = time.perf_counter()
        scans, poses = collect_scans(map_sequences, cfg.points_per_scan, cfg.seed)
        if not scans:
            raise LocalizerError("scr: the map sequences hold no frames to train on")
        val_scans, val_poses = collect_scans(context.validation, cfg.points_per_scan, cfg.seed)
        if not val_scans:
            context.logger.warning("scr: no validation split; keeping the last epoch")
        context.logger.info("scr: %d training and %d validation scans loaded in %.1f s", len(scans),
                            len(val_scans), time.perf_counter() - started)
        try:
            result = train(cfg, scans, poses, val_scans, val_poses, Path(context.work_dir) / "scr",
                           resolve_device(self._device), context.logger)
        except (ScrTrainingError, CheckpointError) as exc:
            raise LocalizerError(f"scr training: {exc}") from exc
        context.logger.info("scr: trained %d epochs in %.0f s, selected epoch %d (score %.3f)",
                            result.epochs_run, result.seconds, result.best_epoch, result.best_score)
        self._load_model(result.model_path)

    def _load_model(self, path: Path) -> None:
        try:
            self._predictor = ScrPredictor.from_checkpoint(path, resolve_device(self._device))
        except CheckpointError as exc:
            raise LocalizerError(str(exc)) from exc
        self._model_path = path

    def localize(self, cloud: PointCloud) -> Pose:
        if self._predictor is None:
            raise LocalizerError("scr: localize() before fit() or load()")
        points = validate_points(cloud.points, source="scr query scan")
        self._last = {}
        try:
            result = self._predictor.predict(points[:, :3])
        except ValueError as exc:
            raise LocalizerError(f"scr: {exc}") from exc
        self._last = {"inlier_ratio": round(result.inlier_ratio, 4),
                      "correspondences": int(result.inliers.size)}
        return Pose.from_matrix(result.matrix)

    def frame_diagnostics(self) -> dict[str, float | int | str | bool]:
        """inlier_ratio: share of the frame's correspondences within the inlier threshold of the
        answer; correspondences: occupied BEV output cells."""
        return dict(self._last)

    def storage_bytes(self) -> int:
        """Bytes of model.pt: float32 weights + BatchNorm statistics + config and normaliser."""
        return 0 if self._model_path is None else int(self._model_path.stat().st_size)

    def save(self, directory: Path) -> None:
        if self._model_path is None:
            raise LocalizerError("scr: nothing to save before fit()")
        target = Path(directory) / MODEL_FILE
        shutil.copyfile(self._model_path, target)
        self._model_path = target

    def load(self, directory: Path) -> None:
        self._load_model(Path(directory) / MODEL_FILE)

    @property
    def predictor(self) -> ScrPredictor | None:
        return self._predictor
