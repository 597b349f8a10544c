"""A simulated spinning LiDAR (HDL-32E-like) cast into a triangle-mesh world with open3d.

open3d is imported here (and only in locbench.sim). Sensor frame: x forward, y left, z up.
A scan is returned as float32 (N, 4): x, y, z in metres in the sensor frame, intensity in [0, 1].
Scans are not motion-distorted: every ray leaves from the scan's ground-truth pose T_world_sensor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LidarModel:
    """Beam layout and range limits. Defaults are an HDL-32E: 32 beams from +10.67 to -30.67 deg."""

    beams: int = 32
    elevation_max_deg: float = 10.67
    elevation_min_deg: float = -30.67
    azimuth_steps: int = 1800
    min_range_m: float = 1.0
    max_range_m: float = 100.0

    def directions(self) -> np.ndarray:
        """Unit ray directions in the sensor frame, (azimuth_steps * beams, 3), azimuth-major."""
        elevation = np.deg2rad(np.linspace(self.elevation_max_deg, self.elevation_min_deg, self.beams))
        azimuth = np.linspace(0.0, 2 * np.pi, self.azimuth_steps, endpoint=False)
        az, el = np.meshgrid(azimuth, elevation, indexing="ij")
        d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)
        return d.reshape(-1, 3)


@dataclass(frozen=True)
class ScanEffects:
    """Per-traversal measurement effects: Gaussian range noise (m, 1 sigma) and the probability
    that a return is dropped (beam dropout; 'weather' raises both)."""

    range_noise_m: float = 0.02
    dropout: float = 0.03


def _to_o3d_mesh(vertices: np.ndarray, triangles: np.ndarray):
    import open3d as o3d

    mesh = o3d.t.geometry.TriangleMesh()
    mesh.vertex.positions = o3d.core.Tensor(np.ascontiguousarray(vertices, dtype=np.float32))
    mesh.triangle.indices = o3d.core.Tensor(np.ascontiguousarray(triangles, dtype=np.uint32))
    return mesh


class MeshScene:
    """A raycasting scene of named object classes, each with a reflectivity (albedo in [0, 1])."""

    def __init__(self, class_meshes: dict[str, tuple[np.ndarray, np.ndarray]],
                 albedo: dict[str, float]):
        import open3d as o3d

        self.scene = o3d.t.geometry.RaycastingScene()
        self._albedo_by_id: dict[int, float] = {}
        for name, (vertices, triangles) in class_meshes.items():
            if len(triangles) == 0:
                continue
            geometry_id = int(self.scene.add_triangles(_to_o3d_mesh(vertices, triangles)))
            self._albedo_by_id[geometry_id] = float(albedo.get(name, 0.5))
        self.empty = not self._albedo_by_id
        self._lut = np.full(max(self._albedo_by_id, default=0) + 2, 0.5, dtype=np.float32)
        for geometry_id, a in self._albedo_by_id.items():
            self._lut[geometry_id] = a

    def cast(self, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cast (R, 6) float32 rays (origin, unit direction). Returns hit distance (R,) (inf on a
        miss), albedo (R,) and unit surface normal (R, 3)."""
        import open3d as o3d

        n = len(rays)
        if self.empty:
            return np.full(n, np.inf, np.float32), np.zeros(n, np.float32), np.zeros((n, 3), np.float32)
        out = self.scene.cast_rays(o3d.core.Tensor(rays))
        t_hit = out["t_hit"].numpy()
        ids = out["geometry_ids"].numpy().astype(np.int64)
        hit = np.isfinite(t_hit)
        albedo = np.where(hit, self._lut[np.where(hit, ids, len(self._lut) - 1)], 0.0)
        return t_hit, albedo.astype(np.float32), out["primitive_normals"].numpy()


def simulate_scan(pose: np.ndarray, lidar: LidarModel, directions: np.ndarray,
                  scenes: list[MeshScene], effects: ScanEffects,
                  rng: np.random.Generator) -> np.ndarray:
    """One scan from sensor pose T_world_sensor (4x4) into the union of `scenes` (nearest hit wins).

    Returns float32 (N, 4) points in the sensor frame (x, y, z m; intensity in [0, 1]); rays that
    miss, fall outside [min_range_m, max_range_m], graze a surface or drop out are left out."""
    rotation = pose[:3, :3]
    world_dirs = directions @ rotation.T
    rays = np.empty((len(directions), 6), dtype=np.float32)
    rays[:, :3] = pose[:3, 3]
    rays[:, 3:] = world_dirs
    best_t = np.full(len(directions), np.inf, dtype=np.float32)
    best_albedo = np.zeros(len(directions), dtype=np.float32)
    best_normal = np.zeros((len(directions), 3), dtype=np.float32)
    for scene in scenes:
        t_hit, albedo, normal = scene.cast(rays)
        closer = t_hit < best_t
        best_t = np.where(closer, t_hit, best_t)
        best_albedo = np.where(closer, albedo, best_albedo)
        best_normal[closer] = normal[closer]
    cos_incidence = np.abs(np.einsum("ij,ij->i", best_normal, world_dirs.astype(np.float32)))
    keep = (np.isfinite(best_t) & (best_t >= lidar.min_range_m) & (best_t <= lidar.max_range_m)
            & (cos_incidence > 0.02))
    if effects.dropout > 0:
        keep &= rng.random(len(keep)) >= effects.dropout
    r = best_t[keep].astype(np.float64)
    if effects.range_noise_m > 0:
        r = r + rng.normal(0.0, effects.range_noise_m, size=r.shape)
    xyz = directions[keep] * r[:, None]
    intensity = best_albedo[keep] * (0.3 + 0.7 * cos_incidence[keep]) * np.exp(-r / 150.0)
    intensity = np.clip(intensity + rng.normal(0.0, 0.02, size=r.shape), 0.0, 1.0)
    return np.column_stack([xyz, intensity]).astype(np.float32)
