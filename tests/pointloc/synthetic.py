"""Small synthetic scans for pointloc tests: a fixed random 'room' seen from random poses."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def room_points(seed: int = 0, count: int = 3000) -> np.ndarray:
    """Points on the walls, floor and a few boxes of a 4 m x 5 m x 2.5 m room (world frame)."""
    rng = np.random.default_rng(seed)
    per = count // 6
    walls = [
        np.column_stack([rng.uniform(0, 4, per), np.zeros(per), rng.uniform(0, 2.5, per)]),
        np.column_stack([rng.uniform(0, 4, per), np.full(per, 5.0), rng.uniform(0, 2.5, per)]),
        np.column_stack([np.zeros(per), rng.uniform(0, 5, per), rng.uniform(0, 2.5, per)]),
        np.column_stack([np.full(per, 4.0), rng.uniform(0, 5, per), rng.uniform(0, 2.5, per)]),
        np.column_stack([rng.uniform(0, 4, per), rng.uniform(0, 5, per), np.zeros(per)]),
        # an asymmetric obstacle, so every pose looks different
        np.column_stack([rng.uniform(0.5, 1.3, per), rng.uniform(3.0, 4.2, per), rng.uniform(0, 1.2, per)]),
    ]
    return np.concatenate(walls).astype(np.float64)


def random_poses(count: int, seed: int = 1, yaw_limit: float = np.pi) -> np.ndarray:
    """T_world_sensor poses inside the room, |yaw| <= yaw_limit (rad), small roll/pitch: [count, 4, 4]."""
    rng = np.random.default_rng(seed)
    poses = np.tile(np.eye(4), (count, 1, 1))
    angles = np.column_stack([rng.uniform(-0.1, 0.1, count), rng.uniform(-0.1, 0.1, count),
                              rng.uniform(-yaw_limit, yaw_limit, count)])
    poses[:, :3, :3] = Rotation.from_euler("xyz", angles).as_matrix()
    poses[:, :3, 3] = np.column_stack([rng.uniform(1, 3, count), rng.uniform(1, 4, count),
                                       rng.uniform(0.3, 0.5, count)])
    return poses


def scans_from_poses(poses: np.ndarray, seed: int = 0, count: int = 3000) -> list[np.ndarray]:
    """The room's points in each pose's sensor frame (float32 [count, 3] per scan)."""
    world = room_points(seed, count)
    scans = []
    for pose in poses:
        r, t = pose[:3, :3], pose[:3, 3]
        scans.append(((world - t) @ r).astype(np.float32))  # R^T (p - t), row-vector form
    return scans
