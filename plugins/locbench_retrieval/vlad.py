"""PointNetVLAD localizer: learned global descriptors of the map frames, nearest-descriptor retrieval.

fit(): samples each map scan once (crop to max_range, `num_points` points, scale by 1/max_range),
trains PointNetVLAD with the lazy quadruplet loss on in-batch tuples (places_per_batch places x
views_per_place scans of the same place from the map traversals), then embeds every map frame into
a DescriptorDatabase (float32 (M, 256), brute-force search at 256-d: see database.py).
localize(): embeds the scan (the same sampling, seeded, so an answer never depends on earlier
frames) and answers the pose of the nearest map descriptor (or a weighted top-k; config).
"""

from __future__ import annotations

import json
import math
import os
import pickle
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

from locbench.environments import fit_environment
from locbench.errors import LocalizerError
from locbench.protocols import Candidate, FitContext
from locbench.types import PointCloud, Pose, Sequence, validate_points
from locbench.results import write_json
from locbench_retrieval.common import (RetrievalLocalizer, dataset_radii, estimate_max_range,
                                       required_candidate_count)
from locbench_retrieval.config import VladConfig
from locbench_retrieval.database import DescriptorDatabase

STATE_VERSION = 1
ARCHITECTURE_FIELDS = ("feature_dim", "num_clusters", "output_dim", "input_transform",
                       "feature_transform", "context_gating")
FEATURE_TRANSFORM_WEIGHT = 1e-3  # PointNet's regulariser weight


def sample_points(points: np.ndarray, num_points: int, max_range_m: float,
                  rng: np.random.Generator) -> np.ndarray:
    """Crop (N, 3|4) sensor-frame points to 3-D range < max_range_m, draw num_points of them
    (with replacement only when fewer remain) and scale by 1 / max_range_m: (num_points, 3) float32."""
    xyz = np.asarray(points, dtype=np.float32)[:, :3]
    kept = xyz[np.einsum("ij,ij->i", xyz, xyz) < max_range_m * max_range_m]
    if len(kept) == 0:
        raise LocalizerError(f"vlad: no point within {max_range_m:.1f} m")
    replace = len(kept) < num_points
    chosen = rng.choice(len(kept), num_points, replace=replace)
    return (kept[chosen] / np.float32(max_range_m)).astype(np.float32)


def resolve_device(requested: str) -> str:
    import torch

    if requested == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if requested.startswith("cuda") and not torch.cuda.is_available():
        raise LocalizerError(f"vlad: device {requested!r} requested but CUDA is not available")
    if requested not in ("cpu",) and not requested.startswith("cuda"):
        raise LocalizerError(f"vlad: unknown device {requested!r}; use auto, cpu or cuda[:N]")
    return requested


class VladLocalizer(RetrievalLocalizer):
    """PointNetVLAD retrieval; the pose answer is the best map frame's pose (top-1 by default)."""

    sequential = False
    trains = True

    def __init__(self, config: VladConfig):
        super().__init__(config)
        self.model = None
        self._inference_model = None  # self.model with BatchNorm folded (built on first embed)
        self.database: DescriptorDatabase | None = None
        self.max_range_m: float | None = None
        self.device = "cpu"
        self.seed = 0 if config.seed is None else int(config.seed)
        self.training_summary: dict = {}
        self._checkpoint_bytes: int | None = None

    # -- model ---------------------------------------------------------------------------------
    def _build_model(self, context_device: str = "auto"):
        """A fresh network on the device: the config's, else (config "auto") the run's, else
        CUDA when present."""
        import torch

        from locbench_retrieval.pointnetvlad import PointNetVLAD

        cfg = self.config
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        self.device = resolve_device(cfg.device if cfg.device != "auto" else (context_device or "auto"))
        model = PointNetVLAD(cfg.feature_dim, cfg.num_clusters, cfg.output_dim, cfg.input_transform,
                             cfg.feature_transform, cfg.context_gating)
        return model.to(self.device)

    def _autocast(self):
        import torch

        mode = self.config.mixed_precision
        # bf16 autocast on CPU was slower than fp32 for this network here (measured), so "auto"
        # enables it on CUDA only.
        device_type = self.device.split(":")[0]
        enabled = mode == "bf16" or (mode == "auto" and device_type == "cuda")
        return torch.autocast(device_type, dtype=torch.bfloat16, enabled=enabled)

    def embed(self, batch: np.ndarray) -> np.ndarray:
        """Descriptors (B, output_dim) float32, unit norm, of sampled point sets (B, N, 3)."""
        import torch

        if self.model is None:
            raise LocalizerError("vlad: not fitted (call fit() or load() first)")
        if self._inference_model is None:
            from locbench_retrieval.pointnetvlad import fold_batchnorm  # noqa: PLC0415

            self._inference_model = fold_batchnorm(self.model)
        with torch.inference_mode(), self._autocast():
            descriptor, _ = self._inference_model(torch.from_numpy(np.ascontiguousarray(batch)).to(self.device))
        return descriptor.float().cpu().numpy().astype(np.float32)

    # -- fitting -------------------------------------------------------------------------------
    def fit(self, map_sequences: list[Sequence], context: FitContext) -> None:
        import torch

        cfg = self.config
        self.seed = int(context.seed if cfg.seed is None else cfg.seed)
        torch.manual_seed(self.seed)
        rng = np.random.default_rng(self.seed)
        environment = fit_environment(map_sequences, context)
        positive_r, negative_r, recall_r = dataset_radii(context, environment)
        positive_r = cfg.positive_radius_m or positive_r
        negative_r = cfg.negative_radius_m or negative_r
        self.max_range_m = float(cfg.max_range_m or estimate_max_range(map_sequences, environment))

        samples, poses = [], []
        for seq in map_sequences:
            seq_poses = seq.frame_poses
            for i in range(len(seq)):
                samples.append(sample_points(seq[i].points, cfg.num_points, self.max_range_m, rng))
                poses.append(seq_poses[i])
        if not samples:
            raise LocalizerError("vlad: the map sequences hold no frames")
        clouds = np.stack(samples)  # (M, num_points, 3)
        poses_arr = np.stack(poses)
        context.logger.info("vlad: %d map frames sampled to %d points (range %.1f m); radii +%.1f / -%.1f m",
                            len(clouds), cfg.num_points, self.max_range_m, positive_r, negative_r)

        self.model = self._build_model(context.device)
        self._inference_model = None
        self._checkpoint_bytes = None
        self.training_summary = self._train(clouds, poses_arr[:, :3, 3], positive_r, negative_r, rng, context)
        descriptors = np.concatenate([self.embed(clouds[s:s + cfg.embed_batch_size])
                                      for s in range(0, len(clouds), cfg.embed_batch_size)])
        self.database = DescriptorDatabase(descriptors, poses_arr, backend=cfg.search_backend)
        if context.validation:
            self.training_summary["validation"] = self._validation_recall(context.validation, recall_r, rng)
        context.logger.info("vlad: fitted: %s", json.dumps(self.training_summary))

    def _train(self, clouds: np.ndarray, positions: np.ndarray, positive_r: float, negative_r: float,
               rng: np.random.Generator, context: FitContext) -> dict:
        import torch

        from locbench_retrieval.pointnetvlad import feature_transform_penalty, lazy_quadruplet_loss

        cfg = self.config
        from scipy.spatial import cKDTree

        tree = cKDTree(positions)
        neighbours = [np.array([j for j in tree.query_ball_point(p, positive_r) if j != i], dtype=int)
                      for i, p in enumerate(positions)]
        anchors = np.array([i for i, n in enumerate(neighbours) if len(n) >= 1])
        summary = {"steps": 0, "seconds": 0.0, "positive_radius_m": positive_r,
                   "negative_radius_m": negative_r, "loss_first": None, "loss_last": None}
        if len(anchors) == 0 or cfg.max_steps == 0:
            context.logger.warning("vlad: no training tuples (no map frame has a positive within "
                                   "%.1f m); descriptors are untrained", positive_r)
            return summary
        train_points = cfg.train_points or cfg.num_points
        optimizer = torch.optim.Adam(self.model.parameters(), lr=cfg.learning_rate,
                                     weight_decay=cfg.weight_decay)
        generator = torch.Generator().manual_seed(self.seed)
        start = time.perf_counter()
        losses = []
        self.model.train()
        for step in range(cfg.max_steps):
            if time.perf_counter() - start > cfg.max_train_seconds:
                break
            batch_index = self._sample_batch(anchors, neighbours, positions, negative_r, rng)
            if cfg.train_points and train_points < clouds.shape[1]:
                pick = np.stack([rng.choice(clouds.shape[1], train_points, replace=False)
                                 for _ in batch_index])
                batch = np.take_along_axis(clouds[batch_index], pick[:, :, None], axis=1)
            else:
                batch = clouds[batch_index]
            if cfg.augment_yaw_deg > 0:
                batch = _random_yaw(batch, cfg.augment_yaw_deg, rng)
            points = torch.from_numpy(np.ascontiguousarray(batch, dtype=np.float32)).to(self.device)
            with self._autocast():
                embeddings, transform = self.model(points)
            loss, stats = lazy_quadruplet_loss(
                embeddings.float(), torch.from_numpy(positions[batch_index]).float().to(self.device),
                positive_r, negative_r, cfg.margin_negative, cfg.margin_other_negative, generator)
            if transform is not None:
                loss = loss + FEATURE_TRANSFORM_WEIGHT * feature_transform_penalty(transform.float())
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            losses.append(float(loss.detach()))
            if step % 20 == 0:
                context.logger.info("vlad: step %d loss %.4f (%.0f s)", step, losses[-1],
                                    time.perf_counter() - start)
        summary.update(steps=len(losses), seconds=round(time.perf_counter() - start, 1),
                       loss_first=float(np.mean(losses[:10])) if losses else None,
                       loss_last=float(np.mean(losses[-10:])) if losses else None)
        return summary

    def _sample_batch(self, anchors: np.ndarray, neighbours: list[np.ndarray], positions: np.ndarray,
                      negative_r: float, rng: np.random.Generator) -> np.ndarray:
        """Indices of places_per_batch x views_per_place map frames: anchors mutually beyond
        negative_r where the map allows (else as far apart as 50 draws find), plus positives."""
        cfg = self.config
        chosen: list[int] = []
        for _ in range(cfg.places_per_batch):
            best, best_gap = None, -1.0
            for _ in range(50):
                candidate = int(rng.choice(anchors))
                gap = (min(np.linalg.norm(positions[chosen] - positions[candidate], axis=1))
                       if chosen else math.inf)
                if gap > best_gap:
                    best, best_gap = candidate, gap
                if gap > negative_r:
                    break
            chosen.append(best)
        batch = []
        for anchor in chosen:
            views = neighbours[anchor]
            extra = rng.choice(views, cfg.views_per_place - 1, replace=len(views) < cfg.views_per_place - 1)
            batch.extend([anchor, *extra.tolist()])
        return np.array(batch, dtype=int)

    def _validation_recall(self, validation: list[Sequence], recall_r: float,
                           rng: np.random.Generator, max_frames: int = 100) -> dict:
        """recall@1 of up to max_frames evenly spaced validation frames (logged, not selected on)."""
        hits, total = 0, 0
        for seq in validation:
            if seq.poses is None or len(seq) == 0:
                continue
            take = np.linspace(0, len(seq) - 1, min(len(seq), max_frames)).astype(int)
            truth = seq.frame_poses[take, :3, 3]
            batch = np.stack([sample_points(seq[int(i)].points, self.config.num_points,
                                            self.max_range_m, rng) for i in take])
            for s in range(0, len(batch), self.config.embed_batch_size):
                _, idx = self.database.search(self.embed(batch[s:s + self.config.embed_batch_size]), 1)
                found = self.database.positions[idx[:, 0]]
                hits += int(np.sum(np.linalg.norm(found - truth[s:s + len(idx)], axis=1) <= recall_r))
                total += len(idx)
        return {"frames": total, "recall@1": hits / total if total else None, "radius_m": recall_r}

    # -- querying ------------------------------------------------------------------------------
    def _require_database(self) -> DescriptorDatabase:
        if self.database is None or self.model is None:
            raise LocalizerError("vlad: not fitted (call fit() or load() first)")
        return self.database

    def candidates(self, cloud: PointCloud | np.ndarray, k: int | None = None) -> list[Candidate]:
        """Ranked map entries, best first; k=None: required_candidate_count. Each candidate's pose is
        the map frame's pose (T_world_sensor); score is the descriptor distance (in [0, 2])."""
        database = self._require_database()
        points = cloud.points if isinstance(cloud, PointCloud) else cloud
        points = validate_points(points, source="vlad query")
        t0 = time.perf_counter()
        # A fixed seed per call: the same scan always gets the same sample (single-shot method).
        sample = sample_points(points, self.config.num_points, self.max_range_m,
                               np.random.default_rng(self.seed))
        descriptor = self.embed(sample[None])
        t1 = time.perf_counter()
        want = required_candidate_count(len(database)) if k is None else max(1, int(k))
        distances, indices = database.search(descriptor, want)
        t_index = time.perf_counter()
        result = [Candidate(Pose(database.poses[int(i)]), float(d), int(i))
                  for d, i in zip(distances[0], indices[0])]
        t2 = time.perf_counter()
        self._last_diagnostics = {"descriptor_ms": 1e3 * (t1 - t0), "search_ms": 1e3 * (t2 - t1),
                                  "index_search_ms": 1e3 * (t_index - t1), "candidates": len(result),
                                  "best_distance": float(distances[0, 0])}
        return result

    # -- state ---------------------------------------------------------------------------------
    def weight_bytes(self) -> int:
        """Bytes of every tensor in the model's state_dict (parameters and batch-norm buffers)."""
        if self.model is None:
            raise LocalizerError("vlad: not fitted (call fit() or load() first)")
        return int(sum(t.numel() * t.element_size() for t in self.model.state_dict().values()))

    def _checkpoint(self) -> bytes:
        """weights.pt's content: torch.save of the state_dict (CPU tensors) into memory."""
        import io

        import torch

        buffer = io.BytesIO()
        torch.save({k: v.cpu() for k, v in self.model.state_dict().items()}, buffer)
        return buffer.getvalue()

    def checkpoint_bytes(self) -> int:
        """Exact size of weights.pt as save() writes it: the tensors plus torch.save's zip/pickle
        records (about 0.3 KiB per tensor; ~20 KiB of 72 MB at the default size)."""
        if self.model is None:
            raise LocalizerError("vlad: not fitted (call fit() or load() first)")
        if self._checkpoint_bytes is None:
            self._checkpoint_bytes = len(self._checkpoint())
        return self._checkpoint_bytes

    def storage_bytes(self) -> int:
        """Descriptor database (M x 256 float32 + (M, 3, 4) float64 poses) plus the checkpoint
        (exact bytes of weights.pt)."""
        return self._require_database().storage_bytes() + self.checkpoint_bytes()

    def save(self, directory: Path) -> None:
        database = self._require_database()
        directory = Path(directory)
        database.save(directory / "database.npz")
        checkpoint = self._checkpoint()
        self._checkpoint_bytes = len(checkpoint)
        fd, tmp = tempfile.mkstemp(prefix="weights.pt.", suffix=".tmp", dir=directory)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(checkpoint)
            os.replace(tmp, directory / "weights.pt")
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        state = {"version": STATE_VERSION, "max_range_m": self.max_range_m, "seed": self.seed,
                 "config": self.config.model_dump(), "training": self.training_summary}
        write_json(directory / "state.json", state)

    def load(self, directory: Path) -> None:
        import torch

        directory = Path(directory)
        try:
            state = json.loads((directory / "state.json").read_text())
        except (OSError, ValueError) as exc:
            raise LocalizerError(f"{directory}: cannot read vlad state ({exc})") from exc
        if state.get("version") != STATE_VERSION:
            raise LocalizerError(f"{directory}: vlad state version {state.get('version')!r}, "
                                 f"expected {STATE_VERSION}")
        saved = state.get("config", {})
        for name in ARCHITECTURE_FIELDS:
            if saved.get(name) != getattr(self.config, name):
                raise LocalizerError(f"{directory}: weights were trained with {name}={saved.get(name)!r}, "
                                     f"config has {getattr(self.config, name)!r}")
        model = self._build_model()
        try:
            weights = torch.load(directory / "weights.pt", map_location=self.device, weights_only=True)
            model.load_state_dict(weights)
        except (OSError, RuntimeError, KeyError, ValueError, EOFError, pickle.UnpicklingError,
                zipfile.BadZipFile) as exc:
            # weights_only=True refuses pickled code with UnpicklingError: it never runs.
            raise LocalizerError(f"{directory / 'weights.pt'}: cannot load vlad weights "
                                 f"({type(exc).__name__}: {exc})") from exc
        self.model = model
        self._inference_model = None
        self._checkpoint_bytes = None
        self.max_range_m = float(state["max_range_m"])
        self.seed = int(state.get("seed", 0))
        self.training_summary = state.get("training", {})
        self.database = DescriptorDatabase.load(directory / "database.npz", backend=self.config.search_backend)


def _random_yaw(batch: np.ndarray, max_deg: float, rng: np.random.Generator) -> np.ndarray:
    """Rotate each (N, 3) set of a (B, N, 3) batch about z by a uniform angle in +-max_deg."""
    angles = np.deg2rad(rng.uniform(-max_deg, max_deg, len(batch)))
    c, s = np.cos(angles), np.sin(angles)
    rot = np.zeros((len(batch), 3, 3), np.float32)
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1.0
    return np.einsum("bnj,bij->bni", batch, rot)
