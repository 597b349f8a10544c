"""A small ray-cast street for tests: boxes and poles beside a curved road, an HDL-32E-like sensor.

Everything in metres, z up. Poses are T_world_sensor. The sensor sits 1.8 m above the ground.
`make_street()` returns map and query Sequences (query laterally offset from the map drive).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from locbench.types import Sequence

SENSOR_HEIGHT_M = 1.8


def _box(center, size, z1):
    cx, cy = center
    hx, hy = size[0] / 2, size[1] / 2
    v = np.array([[cx - hx, cy - hy, 0], [cx + hx, cy - hy, 0], [cx + hx, cy + hy, 0], [cx - hx, cy + hy, 0],
                  [cx - hx, cy - hy, z1], [cx + hx, cy - hy, z1], [cx + hx, cy + hy, z1], [cx - hx, cy + hy, z1]],
                 dtype=np.float32)
    t = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5],
                  [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]], dtype=np.uint32)
    return v, t


def _road(s: np.ndarray) -> np.ndarray:
    """Road centre line (x, y) at arc-length-like parameter s (m): a gentle S curve."""
    return np.column_stack([s, 12.0 * np.sin(s / 40.0)])


def _heading(s: np.ndarray) -> np.ndarray:
    return np.arctan2(12.0 / 40.0 * np.cos(s / 40.0), np.ones_like(s))


@dataclass
class Street:
    scene: object
    length_m: float
    map_sequence: Sequence
    query_sequence: Sequence

    def cast(self, pose: np.ndarray) -> np.ndarray:
        return cast_scan(self.scene, pose)


def build_scene(length_m: float = 160.0, seed: int = 0):
    import open3d as o3d

    rng = np.random.default_rng(seed)
    scene = o3d.t.geometry.RaycastingScene()
    ground_v = np.array([[-60, -60, 0], [length_m + 60, -60, 0], [length_m + 60, 60, 0], [-60, 60, 0]],
                        dtype=np.float32)
    scene.add_triangles(ground_v, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32))
    for s in np.arange(0.0, length_m + 20, 9.0):
        centre = _road(np.array([s]))[0]
        for side in (-1, 1):
            offset = side * rng.uniform(9, 16)
            size = rng.uniform(4, 9, size=2)
            v, t = _box((centre[0] + rng.uniform(-2, 2), centre[1] + offset), size, rng.uniform(4, 14))
            scene.add_triangles(v, t)
        if rng.random() < 0.6:  # a pole near the kerb
            side = rng.choice([-1, 1])
            v, t = _box((centre[0] + rng.uniform(-3, 3), centre[1] + side * rng.uniform(5, 7)), (0.4, 0.4), 5.0)
            scene.add_triangles(v, t)
    return scene


def cast_scan(scene, pose: np.ndarray, beams: int = 32, azimuths: int = 900,
              max_range_m: float = 70.0) -> np.ndarray:
    """(N, 4) float32 sensor-frame points of an HDL-32E-like sweep from pose (T_world_sensor)."""
    import open3d as o3d

    elevation = np.deg2rad(np.linspace(-30.67, 10.67, beams))
    azimuth = np.linspace(0, 2 * np.pi, azimuths, endpoint=False)
    el, az = np.meshgrid(elevation, azimuth, indexing="ij")
    dirs = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1).reshape(-1, 3)
    world_dirs = dirs @ pose[:3, :3].T
    origins = np.broadcast_to(pose[:3, 3], world_dirs.shape)
    rays = o3d.core.Tensor(np.hstack([origins, world_dirs]).astype(np.float32))
    t_hit = scene.cast_rays(rays)["t_hit"].numpy()
    keep = np.isfinite(t_hit) & (t_hit < max_range_m) & (t_hit > 0.5)
    pts = dirs[keep] * t_hit[keep, None]
    return np.hstack([pts, np.zeros((len(pts), 1))]).astype(np.float32)


def drive_poses(s: np.ndarray, lateral_m: float = 0.0, yaw_noise_rad: float = 0.0, seed: int = 0) -> np.ndarray:
    """T_world_sensor (K, 4, 4) along the road at parameters s, offset sideways by lateral_m."""
    rng = np.random.default_rng(seed)
    xy = _road(s)
    heading = _heading(s) + rng.normal(0, yaw_noise_rad, len(s))
    poses = np.tile(np.eye(4), (len(s), 1, 1))
    for k, (p, h) in enumerate(zip(xy, heading)):
        c, sn = np.cos(h), np.sin(h)
        poses[k, :3, :3] = [[c, -sn, 0], [sn, c, 0], [0, 0, 1]]
        poses[k, :3, 3] = [p[0] - sn * lateral_m, p[1] + c * lateral_m, SENSOR_HEIGHT_M]
    return poses


def sequence_from_poses(name: str, scene, poses: np.ndarray, dt_s: float = 0.1) -> Sequence:
    scans = [cast_scan(scene, p) for p in poses]
    return Sequence(name, poses, np.arange(len(poses)) * dt_s, lambda j: scans[j],
                    metadata={"environment": "outdoor"})


def make_street(length_m: float = 160.0) -> Street:
    scene = build_scene(length_m)
    map_seq = sequence_from_poses("map", scene, drive_poses(np.arange(0.0, length_m, 4.0)))
    query_s = np.arange(6.0, length_m - 10, 1.0)  # 1 m per frame (10 m/s at 10 Hz)
    query_seq = sequence_from_poses("query", scene, drive_poses(query_s, lateral_m=1.2, yaw_noise_rad=0.003, seed=1))
    return Street(scene, length_m, map_seq, query_seq)
