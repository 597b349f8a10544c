"""A tiny simulated world for retrieval tests: poles and walls along a circular road, scanned from
poses on the loop (sensor frame = world rotated by the pose; no occlusion, ~3k points per scan)."""

from __future__ import annotations

import numpy as np

from locbench.types import Sequence


def make_world(seed: int = 0, loop_radius_m: float = 60.0, num_objects: int = 220) -> np.ndarray:
    """World points (P, 3), metres: ground rings near the road plus vertical structures whose
    position and height vary along the loop (so places differ)."""
    rng = np.random.default_rng(seed)
    parts = []
    angle = rng.uniform(0, 2 * np.pi, num_objects)
    side = rng.choice([-1.0, 1.0], num_objects)
    offset = loop_radius_m + side * rng.uniform(6.0, 30.0, num_objects)
    centres = np.stack([offset * np.cos(angle), offset * np.sin(angle)], axis=1)
    for (cx, cy), height, width in zip(centres, rng.uniform(2.0, 15.0, num_objects),
                                       rng.uniform(0.3, 6.0, num_objects)):
        n = int(20 + 6 * height)
        xy = np.array([cx, cy]) + rng.uniform(-width / 2, width / 2, (n, 2))
        z = rng.uniform(-1.8, height, n)
        parts.append(np.column_stack([xy, z]))
    ground_angle = rng.uniform(0, 2 * np.pi, 6000)
    ground_r = loop_radius_m + rng.uniform(-8, 8, 6000)
    parts.append(np.column_stack([ground_r * np.cos(ground_angle), ground_r * np.sin(ground_angle),
                                  np.full(6000, -1.8)]))
    return np.concatenate(parts).astype(np.float64)


def loop_poses(num_frames: int, loop_radius_m: float = 60.0, lateral_m: float = 0.0,
               phase: float = 0.0, yaw_noise_deg: float = 0.0, seed: int = 0) -> np.ndarray:
    """Poses (num_frames, 4, 4) on a circle, heading along the tangent (+ optional yaw noise)."""
    rng = np.random.default_rng(seed)
    s = phase + np.arange(num_frames) * 2 * np.pi / num_frames
    r = loop_radius_m + lateral_m
    poses = np.tile(np.eye(4), (num_frames, 1, 1))
    yaw = s + np.pi / 2 + np.deg2rad(rng.uniform(-yaw_noise_deg, yaw_noise_deg, num_frames))
    poses[:, 0, 0], poses[:, 0, 1] = np.cos(yaw), -np.sin(yaw)
    poses[:, 1, 0], poses[:, 1, 1] = np.sin(yaw), np.cos(yaw)
    poses[:, 0, 3], poses[:, 1, 3] = r * np.cos(s), r * np.sin(s)
    return poses


def scan(world: np.ndarray, pose: np.ndarray, max_range_m: float = 70.0, seed: int = 0,
         noise_m: float = 0.03, keep: float = 0.8) -> np.ndarray:
    """Points of `world` within range, in the sensor frame of `pose`, float32 (N, 3)."""
    rng = np.random.default_rng(seed)
    local = (world - pose[:3, 3]) @ pose[:3, :3]
    local = local[np.linalg.norm(local[:, :2], axis=1) < max_range_m]
    local = local[rng.random(len(local)) < keep]
    return (local + rng.normal(0, noise_m, local.shape)).astype(np.float32)


def make_sequence(name: str, world: np.ndarray, poses: np.ndarray, seed: int = 0,
                  environment: str = "outdoor") -> Sequence:
    cache: dict[int, np.ndarray] = {}

    def load(i: int) -> np.ndarray:
        if i not in cache:
            cache[i] = scan(world, poses[i], seed=seed * 100_003 + i)
        return cache[i]

    return Sequence(name, poses, np.arange(len(poses), dtype=np.float64) * 0.1, load,
                    metadata={"environment": environment})
