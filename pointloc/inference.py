"""Deployed PointLoc: a trained network plus its pose normaliser -> T_world_sensor per scan."""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np
import torch

from pointloc.checkpoint import load_checkpoint
from pointloc.config import PointLocConfig
from pointloc.data import PoseNormalizer, inference_sample
from pointloc.model import build_model, fold_batchnorm


def resolve_device(requested: str = "auto") -> torch.device:
    """'auto' -> CUDA when available, else CPU; anything else as torch.device(requested)."""
    if requested == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(requested)


def autocast(device: torch.device, precision: str):
    """bf16 autocast for the network on CPU (AMX) or CUDA; a no-op for fp32."""
    if precision == "bf16":
        return torch.autocast(device.type, dtype=torch.bfloat16)
    return contextlib.nullcontext()


def model_payload(model: torch.nn.Module, config: PointLocConfig, normalizer: PoseNormalizer,
                  **extra) -> dict:
    """What a deployment needs: config, float32 weights, translation normalisation."""
    state = {k: v.detach().to("cpu", copy=True) for k, v in model.state_dict().items()}
    return dict(config=config.model_dump(mode="json"), state_dict=state,
                normalizer=normalizer.to_dict(), **extra)


class PointLocPredictor:
    """Predicts T_world_sensor (4x4 float64) from raw scans [M_i, 3|4] (sensor frame, m).

    Each scan is sampled to `num_points` with an RNG seeded by its contents, so the same scan
    always gives the same pose.
    """

    def __init__(self, model: torch.nn.Module, normalizer: PoseNormalizer, config: PointLocConfig,
                 device: str | torch.device = "auto"):
        self.device = resolve_device(device) if isinstance(device, str) else device
        # BatchNorm folded into the Linear layers: same function, one pass less over the points.
        self.model = fold_batchnorm(model).to(self.device)
        self.normalizer = normalizer
        self.config = config

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str = "auto") -> PointLocPredictor:
        data = load_checkpoint(path)
        config = PointLocConfig(**data["config"])
        model = build_model(config)
        model.load_state_dict(data["state_dict"])
        return cls(model, PoseNormalizer.from_dict(data["normalizer"]), config, device)

    def predict_xyz(self, xyz: np.ndarray) -> np.ndarray:
        """Already-sampled xyz [B, N, 3] -> poses [B, 4, 4]."""
        x = torch.from_numpy(np.ascontiguousarray(xyz, dtype=np.float32)).to(self.device)
        with torch.inference_mode():
            geometry = self.model.geometry(x)
            with autocast(self.device, self.config.precision):
                t, log_q = self.model(x, geometry)
        return self.normalizer.decode(t.float().cpu().numpy(), log_q.float().cpu().numpy())

    def predict(self, points: np.ndarray) -> np.ndarray:
        """One raw scan -> pose [4, 4]."""
        return self.predict_xyz(inference_sample(points, self.config.num_points)[None])[0]

    def predict_many(self, scans: list[np.ndarray], batch_size: int = 16) -> np.ndarray:
        """Raw scans -> poses [M, 4, 4], in batches (predict()'s answers up to float rounding)."""
        out = []
        for start in range(0, len(scans), batch_size):
            xyz = np.stack([inference_sample(s, self.config.num_points)
                            for s in scans[start:start + batch_size]])
            out.append(self.predict_xyz(xyz))
        return np.concatenate(out) if out else np.zeros((0, 4, 4))
