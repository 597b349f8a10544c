"""PointNet++ geometry as pure functions: farthest point sampling, ball query, gathering.

Shape contracts use B = batch, N = input points, S = sampled centres, K = samples per centre,
C = channels. Coordinates are metres in the sensor frame. Index tensors are int64.

The geometry depends on xyz only, so it is computed once per scan *outside* the network
(`compute_geometry`) and the network consumes the indices. Two interchangeable backends:

- "torch": pure PyTorch (runs on CPU and CUDA with the same code); the reference.
- "open3d": open3d.ml's CPU kernels (`furthest_point_sampling`, `ball_query`), about 10x faster
  on CPU; same semantics and, in the tests, the same indices as the torch backend.
- "auto": open3d for CPU tensors when its ops load with the installed torch, else torch.

Semantics (those of the PointNet++ CUDA kernels):
- FPS starts at point 0 and repeatedly adds the point farthest (Euclidean) from the chosen set;
  ties go to the lowest index.
- Ball query returns, per centre, the first K point indices (in index order) with squared distance
  < radius^2, padded with the first such index when fewer than K lie inside the ball. Centres are
  FPS picks of the same cloud, so each ball holds at least its centre.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Literal, Sequence

import torch

from pointloc.errors import PointLocInputError

GeometryBackend = Literal["auto", "torch", "open3d"]

# Distance-matrix elements per ball-query chunk (float32): 2^24 elements = 64 MiB, so memory is
# bounded whatever B, S and N are (a full sort over B x S x N distances costs gigabytes).
BALL_QUERY_CHUNK_ELEMENTS = 1 << 24


def _check_xyz(xyz: torch.Tensor, name: str = "xyz") -> None:
    if xyz.ndim != 3 or xyz.shape[-1] != 3:
        raise PointLocInputError(f"{name} must have shape [B, N, 3], got {list(xyz.shape)}")
    if xyz.shape[1] == 0:
        raise PointLocInputError(f"{name} has no points")


def gather_points(points: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """Pick rows per batch: points [B, N, C], index [B, *I] (int64) -> [B, *I, C]."""
    batch, _, channels = points.shape
    flat = index.reshape(batch, -1)
    picked = torch.gather(points, 1, flat.unsqueeze(-1).expand(-1, -1, channels))
    return picked.reshape(*index.shape, channels)


def farthest_point_sample_torch(xyz: torch.Tensor, num_samples: int) -> torch.Tensor:
    """Pure-PyTorch FPS: xyz [B, N, 3] -> indices [B, S] (int64), S = num_samples <= N."""
    _check_xyz(xyz)
    batch, num_points, _ = xyz.shape
    if not 0 < num_samples <= num_points:
        raise PointLocInputError(f"cannot sample {num_samples} centres from {num_points} points")
    xyz = xyz.float()
    chosen = torch.zeros(batch, num_samples, dtype=torch.long, device=xyz.device)
    min_sq_dist = torch.full((batch, num_points), float("inf"), device=xyz.device)
    farthest = torch.zeros(batch, dtype=torch.long, device=xyz.device)
    rows = torch.arange(batch, device=xyz.device)
    for i in range(num_samples):
        chosen[:, i] = farthest
        centre = xyz[rows, farthest].unsqueeze(1)  # [B, 1, 3]
        sq_dist = ((xyz - centre) ** 2).sum(-1)  # [B, N]
        min_sq_dist = torch.minimum(min_sq_dist, sq_dist)
        farthest = torch.argmax(min_sq_dist, dim=1)  # first maximum on ties
    return chosen


def ball_query_torch(xyz: torch.Tensor, centres: torch.Tensor, radius: float, num_samples: int,
                     chunk_elements: int = BALL_QUERY_CHUNK_ELEMENTS) -> torch.Tensor:
    """Pure-PyTorch ball query: xyz [B, N, 3], centres [B, S, 3] -> indices [B, S, K] (int64).

    Chunked over centres (at most `chunk_elements` distances at a time) and top-k over a sort key
    (index inside the ball, index + N outside), never a full sort: memory O(chunk), not O(S N log N).
    """
    _check_xyz(xyz)
    _check_xyz(centres, "centres")
    batch, num_points, _ = xyz.shape
    num_centres = centres.shape[1]
    k = min(num_samples, num_points)
    xyz = xyz.float()
    centres = centres.float()
    r2 = float(radius) ** 2
    order = torch.arange(num_points, device=xyz.device)
    out = torch.empty(batch, num_centres, num_samples, dtype=torch.long, device=xyz.device)
    step = max(1, chunk_elements // max(1, batch * num_points))
    for start in range(0, num_centres, step):
        c = centres[:, start:start + step]  # [B, s, 3]
        sq_dist = ((c.unsqueeze(2) - xyz.unsqueeze(1)) ** 2).sum(-1)  # [B, s, N]
        key = torch.where(sq_dist < r2, order, order + num_points)
        first = torch.topk(key, k, dim=-1, largest=False, sorted=True).values  # [B, s, k]
        inside = first < num_points
        # Pad with the first index inside the ball (point 0 when the ball is empty).
        pad = torch.where(inside[..., :1], first[..., :1], torch.zeros_like(first[..., :1]))
        idx = torch.where(inside, first, pad)
        if k < num_samples:
            idx = torch.cat([idx, pad.expand(-1, -1, num_samples - k)], dim=-1)
        out[:, start:start + step] = idx
    return out


@functools.lru_cache(maxsize=1)
def open3d_ops():
    """open3d.ml.torch.ops when it imports and runs with the installed torch, else None."""
    try:
        import open3d.ml.torch as ml3d  # noqa: PLC0415 - optional, heavy

        ops = ml3d.ops
        probe = torch.rand(1, 16, 3)
        idx = ops.furthest_point_sampling(probe, 4)
        ops.ball_query(probe, probe[:, :4].contiguous(), 0.5, 4)
        if idx.shape != (1, 4):
            return None
        return ops
    except Exception:  # any import or ABI failure means: use the torch path
        return None


def _use_open3d(xyz: torch.Tensor, backend: GeometryBackend) -> bool:
    if backend == "torch":
        return False
    if backend == "open3d":
        if open3d_ops() is None:
            raise PointLocInputError("geometry backend 'open3d' requested but open3d.ml.torch "
                                     "ops do not load with this torch; use 'torch' or 'auto'")
        if xyz.device.type != "cpu":
            raise PointLocInputError("geometry backend 'open3d' runs on CPU tensors only")
        return True
    return xyz.device.type == "cpu" and open3d_ops() is not None


def farthest_point_sample(xyz: torch.Tensor, num_samples: int,
                          backend: GeometryBackend = "auto") -> torch.Tensor:
    """FPS: xyz [B, N, 3] -> indices [B, S] (int64); see the module docstring for semantics."""
    if _use_open3d(xyz, backend):
        _check_xyz(xyz)
        if not 0 < num_samples <= xyz.shape[1]:
            raise PointLocInputError(f"cannot sample {num_samples} centres from {xyz.shape[1]} points")
        return open3d_ops().furthest_point_sampling(xyz.float().contiguous(), num_samples).long()
    return farthest_point_sample_torch(xyz, num_samples)


def ball_query(xyz: torch.Tensor, centres: torch.Tensor, radius: float, num_samples: int,
               backend: GeometryBackend = "auto") -> torch.Tensor:
    """Ball query: xyz [B, N, 3], centres [B, S, 3] -> indices [B, S, K] (int64)."""
    if _use_open3d(xyz, backend):
        _check_xyz(xyz)
        _check_xyz(centres, "centres")
        return open3d_ops().ball_query(xyz.float().contiguous(), centres.float().contiguous(),
                                       float(radius), int(num_samples)).long()
    return ball_query_torch(xyz, centres, radius, num_samples)


@dataclass(frozen=True)
class LayerSpec:
    """Geometry of one set-abstraction layer: S centres, ball radius (m), K samples per ball."""

    centres: int
    radius: float
    samples: int


def compute_geometry(xyz: torch.Tensor, layers: Sequence[LayerSpec],
                     backend: GeometryBackend = "auto") -> list[tuple[torch.Tensor, torch.Tensor]]:
    """Indices of a stack of SA layers for xyz [B, N, 3].

    Returns one (centre_index [B, S_l], group_index [B, S_l, K_l]) pair per layer; both index the
    previous layer's points (layer 0: the input points).
    """
    _check_xyz(xyz)
    geometry = []
    current = xyz.float()
    for layer in layers:
        centre_index = farthest_point_sample(current, layer.centres, backend)
        centres = gather_points(current, centre_index)
        group_index = ball_query(current, centres, layer.radius, layer.samples, backend)
        geometry.append((centre_index, group_index))
        current = centres
    return geometry
