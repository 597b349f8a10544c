"""The point map: map sequences' scans in the world frame, voxelised (the fitted state of `icp`).

Points are float32 (M, 3) in the world frame, metres. Scans with per-point times are deskewed first
with the ground truth's own motion (constant velocity to the next frame), so a map built from
motion-distorted scans is not smeared along the route. Building it loads each map scan once,
voxelises it, and merges the accumulated points every `merge_every_points` so memory stays bounded
by the map's size rather than the number of scans.
"""

from __future__ import annotations

from typing import Callable, Iterable

import numpy as np

from locbench.deskew import deskew_points, neighbour_motion
from locbench.errors import DatasetError
from locbench.types import Sequence

Downsampler = Callable[[np.ndarray, float], np.ndarray]


def crop_range(points: np.ndarray, max_range_m: float) -> np.ndarray:
    """Keep the points (sensor frame) within max_range_m of the sensor; xyz float64 out."""
    xyz = np.asarray(points[:, :3], dtype=np.float64)
    keep = np.einsum("ij,ij->i", xyz, xyz) <= max_range_m * max_range_m
    return xyz[keep]


def build_point_map(sequences: Iterable[Sequence], *, voxel_m: float, max_range_m: float,
                    frame_stride: int, downsample: Downsampler,
                    merge_every_points: int = 4_000_000) -> np.ndarray:
    """World-frame voxelised map (M, 3) float32 of the sequences' scans (every `frame_stride`-th)."""
    pending: list[np.ndarray] = []
    pending_count = 0
    merged = np.zeros((0, 3))
    used = 0
    for seq in sequences:
        poses = seq.frame_poses  # raises DatasetError without ground truth
        stamps = seq.frame_timestamps
        for i in range(0, len(seq), frame_stride):
            frame = seq[i]
            points = frame.points
            if frame.point_times is not None:
                delta, interval_s = neighbour_motion(poses, stamps, i)
                points = deskew_points(points[:, :3], frame.point_times, delta, interval_s) if interval_s > 0 \
                    else points
            local = downsample(crop_range(points, max_range_m), voxel_m)
            world = local @ poses[i][:3, :3].T + poses[i][:3, 3]
            pending.append(world)
            pending_count += len(world)
            used += 1
            if pending_count >= merge_every_points:
                merged = downsample(np.vstack([merged, *pending]), voxel_m)
                pending, pending_count = [], 0
    if used == 0:
        raise DatasetError("cannot build a point map: the map sequences have no frames")
    merged = downsample(np.vstack([merged, *pending]), voxel_m)
    return np.ascontiguousarray(merged, dtype=np.float32)
