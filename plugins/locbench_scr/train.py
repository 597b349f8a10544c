"""Training and inference of the scene-coordinate network (torch).

Training samples: per map scan a random pool of `points_per_scan` sensor-frame points and its
T_world_sensor. Each epoch every scan is turned by a random yaw about the sensor's z axis and
shifted in x/y (the augmented scan's pose is T_world_sensor @ A^-1, so its points keep their
world coordinates), projected (bev.project), and each occupied output cell's target is the world
position of its mean point. Loss per occupied cell: d = |xyz_pred - xyz_true| (normalised units),
plus, with `reliability`, a binary cross-entropy teaching the reliability output the soft inlier
score exp(-(d / inlier_threshold)^2) of the cell (see cell_loss; the coordinates themselves are
trained on every cell alike).

Model selection: after every epoch the pose of up to `max_validation_scans` validation scans is
solved (weighted RANSAC) and the epoch with the lowest mean (outdoor) / median (indoor)
translation error is kept in model.pt. last.pt (weights, optimiser, scheduler, history) is
written every `checkpoint_every` epochs; a fit restarted on the same work_dir with the same
config resumes from it. Seeds: torch.manual_seed(seed) and one numpy generator per epoch
([seed, epoch]) make a resumed run draw the same batches as an uninterrupted one.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from locbench_scr.bev import BevGrid, project
from locbench_scr.config import ScrConfig
from locbench_scr.model import SceneCoordinateNet
from locbench_scr.ransac import RansacResult, ransac_pose
from pointloc.checkpoint import load_checkpoint, save_checkpoint
from pointloc.data import pose_errors, yaw_matrix
from pointloc.errors import CheckpointError

MODEL_FILE = "model.pt"
LAST_FILE = "last.pt"


class ScrTrainingError(RuntimeError):
    """Training could not run (no scans, a checkpoint of another config, ...)."""


@dataclass(frozen=True)
class SceneNormalizer:
    """Network units <-> world metres: xyz = centre + scale * output. centre [3] is the mean map
    sensor position, scale the largest per-axis standard deviation of the map positions (>= 1 m)."""

    centre: np.ndarray
    scale: float

    @classmethod
    def fit(cls, poses: np.ndarray) -> SceneNormalizer:
        positions = poses[:, :3, 3]
        return cls(positions.mean(axis=0), float(max(1.0, positions.std(axis=0).max())))

    def to_dict(self) -> dict:
        return {"centre": [float(v) for v in self.centre], "scale": self.scale}

    @classmethod
    def from_dict(cls, data: dict) -> SceneNormalizer:
        return cls(np.asarray(data["centre"], dtype=np.float64), float(data["scale"]))


def grid_of(config: ScrConfig) -> BevGrid:
    z_min, z_max = config.height_range_m
    return BevGrid(config.grid_cells, float(config.cell_m), float(z_min), float(z_max),
                   config.height_slices)


def build_network(config: ScrConfig) -> SceneCoordinateNet:
    return SceneCoordinateNet(grid_of(config).channels, tuple(config.widths), config.head_width)


def augment(points: np.ndarray, pose: np.ndarray, yaw_deg: float, shift_m: float,
            keep_min: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Keep a random share in [keep_min, 1] of points [N, 3] (sensor frame), turn them by a yaw in
    +-yaw_deg and shift them by up to +-shift_m in x and y: returns (A p, T_world_sensor @ A^-1),
    the same world points seen from a new pose."""
    points = points[rng.random(len(points)) < rng.uniform(keep_min, 1.0)]
    a = np.eye(4)
    a[:3, :3] = yaw_matrix(np.radians(rng.uniform(-yaw_deg, yaw_deg)))
    a[:2, 3] = rng.uniform(-shift_m, shift_m, size=2)
    moved = points @ a[:3, :3].T + a[:3, 3]
    return moved.astype(np.float32), pose @ np.linalg.inv(a)


def training_batch(scans: list[np.ndarray], poses: np.ndarray, indices: np.ndarray, grid: BevGrid,
                   normalizer: SceneNormalizer, config: ScrConfig, rng: np.random.Generator | None):
    """Tensors of a batch: features [B, C, H, W], offsets [B, 3, Ho, Wo], targets [B, 3, Ho, Wo]
    (normalised world xyz) and mask [B, Ho, Wo] (occupied cells). rng None: no augmentation."""
    w = grid.output_cells
    features = np.zeros((len(indices), grid.channels, grid.cells, grid.cells), np.float32)
    offsets = np.zeros((len(indices), 3, w, w), np.float32)
    targets = np.zeros((len(indices), 3, w * w), np.float32)
    mask = np.zeros((len(indices), w * w), bool)
    for b, i in enumerate(indices):
        points, pose = scans[i], poses[i]
        if rng is not None:
            points, pose = augment(points, pose, float(config.yaw_augmentation_deg),
                                   float(config.shift_augmentation_m), config.keep_points_min, rng)
        proj = project(points, grid)
        features[b], offsets[b] = proj.features, proj.cell_offsets
        world = proj.cell_points @ pose[:3, :3].T + pose[:3, 3]
        targets[b][:, proj.cell_index] = ((world - normalizer.centre) / normalizer.scale).T
        mask[b, proj.cell_index] = True
    return (torch.from_numpy(features), torch.from_numpy(offsets),
            torch.from_numpy(targets.reshape(len(indices), 3, w, w)),
            torch.from_numpy(mask.reshape(len(indices), w, w)))


def cell_loss(output: torch.Tensor, targets: torch.Tensor, mask: torch.Tensor,
              reliability_scale: float | None) -> torch.Tensor:
    """Mean over occupied cells of the coordinate distance d (normalised units), plus, when
    reliability_scale is set, the binary cross-entropy between the reliability logit and the
    soft inlier target exp(-(d / reliability_scale)^2) (d detached: the reliability learns to
    predict the error, it does not down-weight the coordinate loss, and its gradient is bounded)."""
    distance = torch.linalg.vector_norm(output[:, :3] - targets, dim=1)[mask]
    loss = distance.mean()
    if reliability_scale is not None:
        soft_inlier = torch.exp(-(distance.detach() / reliability_scale) ** 2)
        loss = loss + F.binary_cross_entropy_with_logits(output[:, 3][mask], soft_inlier)
    return loss


class ScrPredictor:
    """A trained network and its pose solver: predict(points [N, 3]) -> RansacResult."""

    def __init__(self, net: SceneCoordinateNet, config: ScrConfig, normalizer: SceneNormalizer,
                 device: torch.device):
        self.net = net.to(device).eval()
        self.config = config
        self.grid = grid_of(config)
        self.normalizer = normalizer
        self.device = device

    @classmethod
    def from_checkpoint(cls, path: Path, device: torch.device) -> ScrPredictor:
        data = load_checkpoint(path, map_location=device)
        try:
            config = ScrConfig(**data["config"])
            net = build_network(config)
            net.load_state_dict(data["model"])
            normalizer = SceneNormalizer.from_dict(data["normalizer"])
        except (KeyError, RuntimeError, ValueError) as exc:
            raise CheckpointError(f"{path}: not an scr model ({type(exc).__name__}: {exc})") from exc
        return cls(net, config, normalizer, device)

    def payload(self) -> dict:
        return {"model": self.net.state_dict(), "config": self.config.model_dump(mode="json"),
                "normalizer": self.normalizer.to_dict()}

    def correspondences(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(sensor-frame cell points [K, 3], predicted world xyz [K, 3] (m), weights [K])."""
        proj = project(points, self.grid)
        with torch.inference_mode():
            out = self.net(torch.from_numpy(proj.features[None]).to(self.device),
                           torch.from_numpy(proj.cell_offsets[None]).to(self.device))
        out = out[0].reshape(4, -1)[:, torch.from_numpy(proj.cell_index).to(self.device)]
        out = out.double().cpu().numpy()
        world = self.normalizer.centre + self.normalizer.scale * out[:3].T
        if self.config.reliability:
            weights = 1.0 / (1.0 + np.exp(-out[3]))  # sigmoid of the reliability logit
        else:
            weights = np.ones(len(world))
        return proj.cell_points, world, weights

    def predict(self, points: np.ndarray) -> RansacResult:
        source, target, weights = self.correspondences(points)
        if len(source) < self.config.min_correspondences:
            raise ValueError(f"only {len(source)} occupied BEV cells (need "
                             f"{self.config.min_correspondences}); is the scan inside the grid?")
        return ransac_pose(source, target, weights, threshold=float(self.config.inlier_threshold_m),
                           hypotheses=self.config.ransac_hypotheses,
                           refinement_steps=self.config.refinement_steps, seed=self.config.seed)


@dataclass
class TrainResult:
    model_path: Path
    best_epoch: int
    best_score: float
    epochs_run: int
    seconds: float


def _comparable(config: ScrConfig) -> dict:
    """Config fields that must match for a checkpoint to be resumed (not the runtime ones: a
    resumed fit may get another time budget, device or thread count)."""
    return config.model_dump(mode="json", exclude={"progress", "threads", "device", "max_train_seconds"})


def validate(predictor: ScrPredictor, scans: list[np.ndarray], poses: np.ndarray) -> dict:
    """Pose errors of the validation scans: mean/median translation (m) and rotation (deg)."""
    estimates = np.stack([predictor.predict(points).matrix for points in scans])
    t_err, r_err = pose_errors(estimates, poses)
    return {"val_t_mean": float(t_err.mean()), "val_t_median": float(np.median(t_err)),
            "val_r_mean": float(r_err.mean()), "val_r_median": float(np.median(r_err))}


def train(config: ScrConfig, scans: list[np.ndarray], poses: np.ndarray,
          val_scans: list[np.ndarray], val_poses: np.ndarray, work_dir: Path,
          device: torch.device, log: logging.Logger) -> TrainResult:
    """Train (or resume) in work_dir; returns where the selected model.pt is."""
    if not scans:
        raise ScrTrainingError("no training scans")
    work_dir.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(config.seed)
    grid = grid_of(config)
    normalizer = SceneNormalizer.fit(poses)
    net = build_network(config).to(device)
    optimizer = torch.optim.AdamW(net.parameters(), lr=config.learning_rate,
                                  weight_decay=config.weight_decay)
    steps_per_epoch = math.ceil(len(scans) / config.batch_size)
    scheduler = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=config.learning_rate,
                                                    total_steps=config.epochs * steps_per_epoch,
                                                    pct_start=0.15)
    reliability_scale = (float(config.inlier_threshold_m) / normalizer.scale if config.reliability
                         else None)
    statistic = "val_t_median" if config.environment == "indoor" else "val_t_mean"
    start_epoch, best_epoch, best_score, spent, history = 0, -1, math.inf, 0.0, []
    last_path, model_path = work_dir / LAST_FILE, work_dir / MODEL_FILE
    if last_path.is_file():
        state = load_checkpoint(last_path, map_location=device)
        if state.get("comparable") != _comparable(config):
            raise ScrTrainingError(f"{last_path}: a checkpoint of another config; remove it or "
                                   "use another work_dir")
        net.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        start_epoch, best_epoch, best_score = state["epoch"] + 1, state["best_epoch"], state["best_score"]
        spent, history = float(state["seconds"]), list(state["history"])
        torch.set_rng_state(state["torch_rng"])
        log.info("scr: resuming after epoch %d from %s", state["epoch"], last_path)
    val_pick = (np.linspace(0, len(val_scans) - 1, min(len(val_scans), config.max_validation_scans))
                .round().astype(int) if val_scans else np.zeros(0, int))
    predictor = ScrPredictor(net, config, normalizer, device)
    started = time.perf_counter() - spent
    epoch = start_epoch - 1
    for epoch in range(start_epoch, config.epochs):
        rng = np.random.default_rng([config.seed, epoch])
        order = rng.permutation(len(scans))
        net.train()
        losses = []
        for first in range(0, len(order), config.batch_size):
            features, offsets, targets, mask = (t.to(device) for t in training_batch(
                scans, poses, order[first:first + config.batch_size], grid, normalizer, config, rng))
            loss = cell_loss(net(features, offsets), targets, mask, reliability_scale)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            scheduler.step()
            losses.append(float(loss.detach()))
        net.eval()
        row = {"epoch": epoch, "loss": float(np.mean(losses)), "lr": scheduler.get_last_lr()[0]}
        if len(val_pick):
            row.update(validate(predictor, [val_scans[i] for i in val_pick], val_poses[val_pick]))
            score = row[statistic]
        else:
            score = -float(epoch)  # no validation split: keep the last epoch
        if score < best_score:
            best_epoch, best_score = epoch, float(score)
            save_checkpoint(model_path, predictor.payload())
        row["seconds"] = time.perf_counter() - started
        history.append(row)
        log.info("scr: epoch %d %s", epoch, {k: round(v, 4) for k, v in row.items()})
        out_of_time = config.max_train_seconds is not None and row["seconds"] > config.max_train_seconds
        if (epoch + 1) % config.checkpoint_every == 0 or out_of_time or epoch + 1 == config.epochs:
            save_checkpoint(last_path, {
                "model": net.state_dict(), "optimizer": optimizer.state_dict(),
                "scheduler": scheduler.state_dict(), "epoch": epoch, "best_epoch": best_epoch,
                "best_score": best_score, "seconds": row["seconds"], "history": history,
                "comparable": _comparable(config), "torch_rng": torch.get_rng_state()})
        if out_of_time:
            log.warning("scr: max_train_seconds %.0f reached after epoch %d", config.max_train_seconds,
                        epoch)
            break
    if not model_path.is_file():
        raise ScrTrainingError(f"{work_dir}: no epoch finished, no model.pt")
    return TrainResult(model_path, best_epoch, best_score, epoch + 1, time.perf_counter() - started)
