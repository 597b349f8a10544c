"""Training PointLoc: Adam, learnable-weight L1 loss, validation-based model selection, resume,
per-epoch CSV (and TensorBoard when installed), DistributedDataParallel under torchrun.

Files written into the work directory:
- `model.pt`: the selected model (best validation score; the last epoch without validation):
  config, float32 weights, translation mean/std, epoch, versions. What a deployment ships.
- `last.pt`: everything to resume (model, loss weights, optimizer, scheduler, epoch, best so far).
- `metrics.csv`: one row per epoch; `tensorboard/` when tensorboard is installed.

Structure: `train` = `_setup` (config resolution, seeding, model/optimizer, resume) ->
per epoch `_train_epoch`, then on rank 0 `_finish_epoch` (`_validate`, model selection,
`_save_model` / `_save_resume_state`) -> `_time_is_up`; `_Run` holds the state they share.

Command line (also under `torchrun --nproc_per_node K`; gloo on CPU, nccl on CUDA):
    python -m pointloc.train --train train.npz [--val val.npz] --out DIR [--config cfg.yaml]
                             [--set key=value ...]
with npz files holding `points` [M, P, 3] float32 and `poses` [M, 4, 4] (T_world_sensor).
"""

from __future__ import annotations

import argparse
import csv
import logging
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
import torch.distributed as dist
from torch import nn

from pointloc.checkpoint import load_checkpoint, save_checkpoint
from pointloc.config import PointLocConfig, load_config
from pointloc.data import (PoseNormalizer, ScanSet, inference_sample, pose_errors,
                           rotations_to_log_quaternions, sample_points, yaw_matrix)
from pointloc.errors import PointLocInputError
from pointloc.inference import autocast, model_payload, resolve_device
from pointloc.losses import PoseLoss
from pointloc.model import build_model
from pointloc.ops import farthest_point_sample, gather_points

logger = logging.getLogger("pointloc")

# Config keys that may change between a run and its resumption without invalidating last.pt.
RESUMABLE_CHANGES = {"epochs", "progress", "threads", "device", "validate_every", "checkpoint_every"}
METRIC_FIELDS = ["epoch", "train_loss", "train_t_l1", "train_q_l1", "beta", "gamma", "lr",
                 "val_t_mean_m", "val_t_median_m", "val_r_mean_deg", "val_r_median_deg",
                 "val_score", "best", "seconds"]


@dataclass
class TrainResult:
    model_path: Path
    best_epoch: int
    best_score: float | None
    history: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0


class _TrainStep(nn.Module):
    """Network + loss in one module, so DDP all-reduces the loss weights' gradients too."""

    def __init__(self, net: nn.Module, loss: PoseLoss, device: torch.device, precision: str):
        super().__init__()
        self.net = net
        self.loss = loss
        self.device = device
        self.precision = precision

    def forward(self, xyz, geometry, t_true, q_true):
        with autocast(self.device, self.precision):
            t_pred, q_pred = self.net(xyz, geometry)
        loss, parts = self.loss(t_pred, q_pred, t_true, q_true)
        return loss, torch.tensor([parts["t_l1"], parts["q_l1"]])


def _distributed() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def _comparable(config_dict: dict) -> dict:
    return {k: v for k, v in config_dict.items() if k not in RESUMABLE_CHANGES}


def _lr_factor(config: PointLocConfig) -> Callable[[int], float]:
    if config.lr_schedule == "constant":
        return lambda epoch: 1.0
    return lambda epoch: 0.5 * (1.0 + math.cos(math.pi * min(epoch, config.epochs) / config.epochs))


def mean_pose_errors(train_poses: np.ndarray, val_poses: np.ndarray) -> tuple[float, float]:
    """Mean t (m) / r (deg) errors of always answering the training mean pose (the yardstick)."""
    log_q = rotations_to_log_quaternions(train_poses[:, :3, :3]).mean(axis=0, keepdims=True)
    mean_pose = PoseNormalizer(np.zeros(3), np.ones(3)).decode(
        train_poses[:, :3, 3].mean(axis=0, keepdims=True), log_q)
    t_err, r_err = pose_errors(np.repeat(mean_pose, len(val_poses), axis=0), val_poses)
    return float(t_err.mean()), float(r_err.mean())


def predict_scans(net: nn.Module, scans: list[np.ndarray], normalizer: PoseNormalizer,
                  config: PointLocConfig, device: torch.device, batch_size: int) -> np.ndarray:
    """Inference-time sampling and prediction for a list of scans -> poses [M, 4, 4]."""
    was_training = net.training
    net.eval()
    out = []
    with torch.inference_mode():
        for start in range(0, len(scans), batch_size):
            xyz = np.stack([inference_sample(s, config.num_points) for s in scans[start:start + batch_size]])
            x = torch.from_numpy(xyz).to(device)
            geometry = net.geometry(x)
            with autocast(device, config.precision):
                t, q = net(x, geometry)
            out.append(normalizer.decode(t.float().cpu().numpy(), q.float().cpu().numpy()))
    net.train(was_training)
    return np.concatenate(out)


def resolve_radii(config: PointLocConfig, scans: ScanSet, max_scans: int = 24) -> PointLocConfig:
    """Fix sa_radii = 'auto' to measured radii (metres) on up to `max_scans` training scans.

    Layer l's radius is the median, over its FPS centres, of the distance to the K_l-th nearest
    point of layer l-1, so a typical ball holds K_l distinct points. Fixed radii do not carry
    over between clouds: FPS spreads few centres over a street-sized scan and balls sized for a
    room then hold only their own centre, which leaves the upper SA layers with nothing to pool.
    """
    if config.sa_radii != "auto" or config.architecture != "pointloc":
        return config
    chosen = np.linspace(0, len(scans) - 1, min(max_scans, len(scans))).round().astype(int)
    xyz = torch.from_numpy(np.stack([inference_sample(scans.points[i], config.num_points)
                                     for i in np.unique(chosen)]))
    radii = []
    with torch.no_grad():
        for centres, samples in zip(config.sa_centres, config.sa_samples):
            index = farthest_point_sample(xyz, centres, config.geometry_backend)
            picked = gather_points(xyz, index)
            k = min(samples, xyz.shape[1])
            kth = torch.cat([torch.cdist(picked[b:b + 1], xyz[b:b + 1]).topk(k, largest=False).values[..., -1]
                             for b in range(xyz.shape[0])], dim=1)
            radii.append(round(float(kth.median()), 4))
            xyz = picked
    radii = [max(r, 1e-4) for r in radii]
    logger.info("pointloc: sa_radii auto -> %s m", radii)
    return config.model_copy(update={"sa_radii": radii})


def _pools(scans: ScanSet, config: PointLocConfig) -> list[np.ndarray]:
    """Per-scan resampling pools of pool_factor * num_points points (seeded)."""
    size = int(round(config.pool_factor * config.num_points))
    pools = []
    for i, points in enumerate(scans.points):
        if points.shape[0] <= size:
            pools.append(np.ascontiguousarray(points[:, :3], dtype=np.float32))
        else:
            pools.append(sample_points(points, size, np.random.default_rng([config.seed, 7, i])))
    return pools


def _epoch_batch(pools: list[np.ndarray], indices: np.ndarray, config: PointLocConfig,
                 epoch: int, poses: np.ndarray | None = None):
    """Sampled (and augmented) xyz [B, N, 3]; with `poses` [M, 4, 4] also the batch's label poses
    [B, 4, 4] (changed by yaw augmentation)."""
    draw = epoch if config.resample_each_epoch else 0
    batch, labels = [], []
    for i in indices:
        rng = np.random.default_rng([config.seed, draw, int(i)])
        xyz = sample_points(pools[i], config.num_points, rng)
        if config.jitter_m > 0:
            xyz = xyz + rng.normal(0.0, config.jitter_m, xyz.shape).astype(np.float32)
        pose = poses[i] if poses is not None else None
        if config.yaw_augmentation_deg > 0:
            turn = yaw_matrix(np.radians(rng.uniform(-config.yaw_augmentation_deg,
                                                     config.yaw_augmentation_deg)))
            xyz = (xyz @ turn.T.astype(np.float32)).astype(np.float32)  # p' = Rz p
            if pose is not None:
                pose = pose.copy()
                pose[:3, :3] = pose[:3, :3] @ turn.T  # T' = T Rz^-1: same world points
        batch.append(xyz)
        labels.append(pose)
    if poses is None:
        return np.stack(batch)
    return np.stack(batch), np.stack(labels)


class _TensorBoard:
    """SummaryWriter when tensorboard is installed; otherwise does nothing."""

    def __init__(self, directory: Path, enabled: bool):
        self.writer = None
        if enabled:
            try:
                from torch.utils.tensorboard import SummaryWriter  # noqa: PLC0415

                self.writer = SummaryWriter(str(directory))
            except Exception:  # tensorboard not installed
                self.writer = None

    def log(self, row: dict[str, Any]) -> None:
        if self.writer is None:
            return
        for key, value in row.items():
            if key != "epoch" and isinstance(value, (int, float)) and value == value:
                self.writer.add_scalar(key, value, row["epoch"])
        self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


@dataclass
class _Run:
    """The state of one training run, shared by its phases (setup, epochs, validation, checkpoints).
    Only rank 0 (of `world` processes) validates and writes files."""

    config: PointLocConfig
    device: torch.device
    rank: int
    world: int
    train_set: ScanSet
    val_set: ScanSet | None
    normalizer: PoseNormalizer
    t_targets: np.ndarray  # [M, 3] encoded translations of train_set
    q_targets: np.ndarray  # [M, 3] log quaternions of train_set
    net: nn.Module
    loss_fn: PoseLoss
    step_module: nn.Module  # _TrainStep, wrapped in DistributedDataParallel when world > 1
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LambdaLR
    work_dir: Path
    config_dict: dict[str, Any]
    start_epoch: int = 0
    best_epoch: int = -1
    best_score: float | None = None
    history: list[dict[str, Any]] = field(default_factory=list)
    tensorboard: _TensorBoard | None = None
    baseline: tuple[float, float] | None = None  # mean-pose (t m, r deg) on the validation split
    pools: list[np.ndarray] = field(default_factory=list)
    val_scans: list[np.ndarray] = field(default_factory=list)
    steps_per_epoch: int = 0

    @property
    def last_path(self) -> Path:
        return self.work_dir / "last.pt"

    @property
    def model_path(self) -> Path:
        return self.work_dir / "model.pt"

    @property
    def csv_path(self) -> Path:
        return self.work_dir / "metrics.csv"


def train(config: PointLocConfig, train_set: ScanSet, val_set: ScanSet | None,
          work_dir: str | Path, *, device: str | None = None, resume: bool = True,
          rank_weights_dir: str | Path | None = None) -> TrainResult:
    """Train (or resume training) and return where the selected model was written.

    device overrides config.device when given and not 'auto'. Under torch.distributed each rank
    trains on its shard of every epoch; rank 0 validates and writes files.
    `rank_weights_dir`: every rank also saves its final weights there (replica checks).
    """
    started = time.perf_counter()
    run = _setup(config, train_set, val_set, Path(work_dir), device, resume)
    config = run.config
    progress = _progress(config, run.rank, config.epochs * run.steps_per_epoch,
                         run.start_epoch * run.steps_per_epoch)
    run.net.train()
    for epoch in range(run.start_epoch, config.epochs):
        epoch_start = time.perf_counter()
        row = _train_epoch(run, epoch, progress)
        if run.rank == 0:
            _finish_epoch(run, epoch, row, epoch_start)
        if _time_is_up(run, started) and epoch < config.epochs - 1:
            if run.rank == 0:
                logger.warning("pointloc: max_train_seconds %.0f s reached after epoch %d of %d",
                               config.max_train_seconds, epoch + 1, config.epochs)
                if not run.model_path.exists() or run.val_set is None:
                    _save_model(run, epoch, None)
                    run.best_epoch = epoch
            break
    progress.close()
    run.tensorboard.close()
    if rank_weights_dir is not None:
        Path(rank_weights_dir).mkdir(parents=True, exist_ok=True)
        torch.save(_unwrap(run.step_module).state_dict(), Path(rank_weights_dir) / f"rank{run.rank}.pt")
    if run.world > 1:
        dist.barrier()
    return TrainResult(run.model_path, run.best_epoch, run.best_score, run.history,
                       time.perf_counter() - started)


# -- setup ------------------------------------------------------------------------------------
def _setup(config: PointLocConfig, train_set: ScanSet, val_set: ScanSet | None, work_dir: Path,
           device: str | None, resume: bool) -> _Run:
    """Resolve the config (auto radii, auto yaw augmentation), seed, build the model, loss,
    optimizer and schedule, restore last.pt when resuming, and prepare the data of every epoch."""
    work_dir.mkdir(parents=True, exist_ok=True)
    rank, world = _distributed()
    if config.threads:
        torch.set_num_threads(config.threads)
    requested = device if device not in (None, "auto") else config.device
    dev = resolve_device(requested)
    if world > 1 and dev.type == "cuda" and dev.index is None:
        dev = torch.device("cuda", int(os.environ.get("LOCAL_RANK", rank)))
    if config.max_train_scans and len(train_set) > config.max_train_scans:
        keep = np.linspace(0, len(train_set) - 1, config.max_train_scans).round().astype(int)
        train_set = ScanSet([train_set.points[i] for i in keep], train_set.poses[keep])

    config = resolve_radii(config, train_set)
    if config.yaw_augmentation_deg == "auto":
        config = config.model_copy(update={
            "yaw_augmentation_deg": 180.0 if config.environment == "indoor" else 0.0})
    torch.manual_seed(config.seed)
    np.random.seed(config.seed % (2 ** 32))
    normalizer = PoseNormalizer.fit(train_set.poses, config.standardize_translation)
    t_targets, q_targets = normalizer.encode(train_set.poses)
    net = build_model(config).to(dev)
    loss_fn = PoseLoss(config.beta0, config.gamma0, config.learn_loss_weights).to(dev)
    step_module: nn.Module = _TrainStep(net, loss_fn, dev, config.precision)
    optimizer = torch.optim.Adam([p for p in step_module.parameters() if p.requires_grad],
                                 lr=config.learning_rate, betas=tuple(config.adam_betas),
                                 weight_decay=config.weight_decay)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, _lr_factor(config))
    run = _Run(config, dev, rank, world, train_set, val_set, normalizer, t_targets, q_targets, net,
               loss_fn, step_module, optimizer, scheduler, work_dir, config.model_dump(mode="json"))
    if resume and run.last_path.exists():
        _restore(run)
    if world > 1:
        run.step_module = nn.parallel.DistributedDataParallel(
            step_module, device_ids=[dev.index] if dev.type == "cuda" else None)

    run.history = _read_history(run.csv_path, run.start_epoch) if rank == 0 else []
    if rank == 0:
        _write_history(run.csv_path, run.history)
    run.tensorboard = _TensorBoard(work_dir / "tensorboard", rank == 0)
    run.baseline = mean_pose_errors(train_set.poses, val_set.poses) if val_set is not None else None
    run.pools = _pools(train_set, config)
    run.val_scans = list(val_set.points) if val_set is not None else []

    per_rank = len(train_set) // world
    run.steps_per_epoch = sum(1 for s in range(0, per_rank, config.batch_size)
                              if min(config.batch_size, per_rank - s) >= 2)
    if run.steps_per_epoch == 0:
        raise PointLocInputError(f"{len(train_set)} training scans over {world} process(es) leave "
                                 "no batch of at least 2 scans (BatchNorm needs 2)")
    return run


def _restore(run: _Run) -> None:
    """Continue from last.pt when it was written with a comparable config (else start afresh)."""
    state = load_checkpoint(run.last_path)
    if _comparable(state["config"]) == _comparable(run.config_dict):
        run.step_module.load_state_dict(state["train_state"])
        run.optimizer.load_state_dict(state["optimizer"])
        run.scheduler.load_state_dict(state["scheduler"])
        run.start_epoch = state["epoch"] + 1
        run.best_epoch, run.best_score = state["best_epoch"], state["best_score"]
        torch.set_rng_state(state["torch_rng"])
        if run.rank == 0:
            logger.info("resuming from %s at epoch %d", run.last_path, run.start_epoch)
    elif run.rank == 0:
        logger.warning("%s was written with another config; starting afresh", run.last_path)


# -- one epoch --------------------------------------------------------------------------------
def _train_epoch(run: _Run, epoch: int, progress) -> dict[str, Any]:
    """One pass over this rank's shard of a seeded permutation of the training scans; steps the
    schedule, averages BatchNorm statistics over ranks. Returns the epoch's training row."""
    config, dev, net = run.config, run.device, run.net
    order = np.random.default_rng([config.seed, 1000 + epoch]).permutation(len(run.train_set))
    per_rank = len(run.train_set) // run.world
    mine = order[: per_rank * run.world][run.rank::run.world]
    sums = np.zeros(3)
    steps = 0
    for start in range(0, len(mine), config.batch_size):
        indices = mine[start:start + config.batch_size]
        if len(indices) < 2:
            continue  # BatchNorm cannot train on one sample
        xyz, label_poses = _epoch_batch(run.pools, indices, config, epoch, run.train_set.poses)
        x = torch.from_numpy(xyz).to(dev)
        geometry = net.geometry(x)
        if config.yaw_augmentation_deg > 0:
            t_np, q_np = run.normalizer.encode(label_poses)
        else:
            t_np, q_np = run.t_targets[indices], run.q_targets[indices]
        t_true = torch.from_numpy(t_np).to(dev)
        q_true = torch.from_numpy(q_np).to(dev)
        loss, parts = run.step_module(x, geometry, t_true, q_true)
        run.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if config.grad_clip_norm:
            nn.utils.clip_grad_norm_(run.step_module.parameters(), config.grad_clip_norm)
        run.optimizer.step()
        sums += [float(loss.detach()), float(parts[0]), float(parts[1])]
        steps += 1
        progress.update(1)
        progress.set_postfix(epoch=epoch, loss=f"{float(loss.detach()):.3f}")
    lr = run.optimizer.param_groups[0]["lr"]
    run.scheduler.step()
    if run.world > 1:
        _average_buffers(net, run.world)
    return {"epoch": epoch, "train_loss": sums[0] / steps, "train_t_l1": sums[1] / steps,
            "train_q_l1": sums[2] / steps, "beta": float(run.loss_fn.beta.detach()),
            "gamma": float(run.loss_fn.gamma.detach()), "lr": lr}


# -- validation -------------------------------------------------------------------------------
def _validate(run: _Run) -> dict[str, float]:
    """Errors on the validation split and the selection score: the chosen statistic (median
    indoors under 'auto', else mean) of t and r errors, each relative to the mean-pose yardstick,
    summed (so metres and degrees weigh alike). Lower is better."""
    config = run.config
    poses = predict_scans(run.net, run.val_scans, run.normalizer, config, run.device, max(config.batch_size, 8))
    t_err, r_err = pose_errors(poses, run.val_set.poses)
    median = config.selection_statistic == "median" or (
        config.selection_statistic == "auto" and config.environment == "indoor")
    stat = np.median if median else np.mean
    score = float(stat(t_err) / max(run.baseline[0], 1e-9) + stat(r_err) / max(run.baseline[1], 1e-9))
    return {"val_t_mean_m": float(t_err.mean()), "val_t_median_m": float(np.median(t_err)),
            "val_r_mean_deg": float(r_err.mean()), "val_r_median_deg": float(np.median(r_err)),
            "val_score": score}


# -- model selection and checkpoints (rank 0) -------------------------------------------------
def _finish_epoch(run: _Run, epoch: int, row: dict[str, Any], epoch_start: float) -> None:
    """Validate when due, keep the model when it is the best so far (the last epoch without
    validation), record the row (history, metrics.csv, TensorBoard) and write last.pt when due."""
    config = run.config
    last_epoch = epoch == config.epochs - 1
    improved = False
    if run.val_set is not None and ((epoch + 1) % config.validate_every == 0 or last_epoch):
        row.update(_validate(run))
        improved = run.best_score is None or row["val_score"] < run.best_score
    elif run.val_set is None:
        improved = last_epoch
    if improved:
        run.best_epoch, run.best_score = epoch, row.get("val_score")
        _save_model(run, epoch, run.best_score)
    row.update(best=int(improved), seconds=time.perf_counter() - epoch_start)
    run.history.append(row)
    _append_history(run.csv_path, row)
    run.tensorboard.log(row)
    if (epoch + 1) % config.checkpoint_every == 0 or last_epoch:
        _save_resume_state(run, epoch)
    logger.info("epoch %d/%d loss %.4f%s (%.1f s)", epoch + 1, config.epochs, row["train_loss"],
                f" val t {row['val_t_mean_m']:.3f} m r {row['val_r_mean_deg']:.2f} deg"
                if "val_t_mean_m" in row else "", row["seconds"])


def _save_model(run: _Run, epoch: int, val_score: float | None) -> None:
    """model.pt: what a deployment ships (config, weights, normalizer, epoch, score)."""
    save_checkpoint(run.model_path, model_payload(run.net, run.config, run.normalizer, epoch=epoch,
                                                  val_score=val_score))


def _save_resume_state(run: _Run, epoch: int) -> None:
    """last.pt: everything `_restore` needs to continue after `epoch`."""
    save_checkpoint(run.last_path, dict(
        config=run.config_dict, train_state=_unwrap(run.step_module).state_dict(),
        optimizer=run.optimizer.state_dict(), scheduler=run.scheduler.state_dict(), epoch=epoch,
        best_epoch=run.best_epoch, best_score=run.best_score, torch_rng=torch.get_rng_state(),
        normalizer=run.normalizer.to_dict()))


def _time_is_up(run: _Run, started: float) -> bool:
    """max_train_seconds passed since `started`; under DDP rank 0's clock decides for all ranks."""
    limit = run.config.max_train_seconds
    stop = torch.tensor([1.0 if limit and time.perf_counter() - started > limit else 0.0])
    if run.world > 1:
        dist.broadcast(stop, src=0)
    return bool(stop.item())


def _average_buffers(net: nn.Module, world: int) -> None:
    """Average BatchNorm running statistics over ranks, so every replica ends identical (DDP
    syncs gradients, hence weights, but each rank updates its running stats on its own shard)."""
    for buffer in net.buffers():
        if buffer.is_floating_point():
            dist.all_reduce(buffer, op=dist.ReduceOp.SUM)
            buffer.div_(world)


def _unwrap(module: nn.Module) -> nn.Module:
    return module.module if isinstance(module, nn.parallel.DistributedDataParallel) else module


def _progress(config: PointLocConfig, rank: int, total: int, initial: int):
    from tqdm.auto import tqdm  # noqa: PLC0415

    return tqdm(total=total, initial=initial, desc="pointloc training", unit="batch",
                disable=not config.progress or rank != 0, dynamic_ncols=True)


def _read_history(path: Path, before_epoch: int) -> list[dict[str, Any]]:
    """Rows of an earlier run's metrics.csv for epochs < before_epoch (resume drops the rest)."""
    if before_epoch == 0 or not path.exists():
        return []
    with path.open(newline="") as handle:
        rows = [dict(r) for r in csv.DictReader(handle)]
    kept = []
    for r in rows:
        if int(r["epoch"]) < before_epoch:
            kept.append({k: (float(v) if k != "epoch" and v not in ("", None) else v) for k, v in r.items()})
            kept[-1]["epoch"] = int(r["epoch"])
    return kept


def _write_history(path: Path, rows: list[dict[str, Any]]) -> None:
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=METRIC_FIELDS, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row.get(k, "") for k in METRIC_FIELDS})
    os.replace(tmp, path)


def _append_history(path: Path, row: dict[str, Any]) -> None:
    with path.open("a", newline="") as handle:
        csv.DictWriter(handle, fieldnames=METRIC_FIELDS, extrasaction="ignore").writerow(
            {k: row.get(k, "") for k in METRIC_FIELDS})


def _parse_overrides(pairs: list[str]) -> dict[str, Any]:
    import yaml  # noqa: PLC0415

    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep:
            raise SystemExit(f"--set expects key=value, got {pair!r}")
        out[key.strip()] = yaml.safe_load(value)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pointloc.train", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--train", required=True, type=Path, help="npz with points, poses")
    parser.add_argument("--val", type=Path, help="npz for model selection (never the test split)")
    parser.add_argument("--out", required=True, type=Path, help="work directory")
    parser.add_argument("--config", type=Path, help="YAML config (keys of PointLocConfig)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--no-resume", action="store_true")
    parser.add_argument("--rank-weights-dir", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")

    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1:
        backend = "nccl" if torch.cuda.is_available() else "gloo"
        if backend == "nccl":
            torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))
        dist.init_process_group(backend=backend)
    try:
        config = load_config(args.config, **_parse_overrides(args.set))
        result = train(config, ScanSet.load_npz(args.train),
                       ScanSet.load_npz(args.val) if args.val else None, args.out,
                       resume=not args.no_resume, rank_weights_dir=args.rank_weights_dir)
        if _distributed()[0] == 0:
            print(f"model: {result.model_path} (epoch {result.best_epoch}, score {result.best_score})")
    finally:
        if world > 1 and dist.is_initialized():
            dist.destroy_process_group()
    return 0


if __name__ == "__main__":
    sys.exit(main())
