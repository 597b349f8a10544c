"""A simulated spinning LiDAR (HDL-32E-like) cast into a triangle-mesh world with open3d.

open3d is imported here (and only in locbench.sim). Sensor frame: x forward, y left, z up.
A scan is returned as float32 (N, 4): x, y, z in metres in the sensor frame, intensity in [0, 1].
By default scans are not motion-distorted: every ray leaves from the scan's ground-truth pose
T_world_sensor. `simulate_sweep` models a rolling-shutter sweep instead: azimuth column c fires at its
own time and from its own pose, and its points are in the sensor frame of that instant (what a real
spinning LiDAR reports), with per-point times.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from locbench.geometry import yaw_of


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
        miss), geometry id (R,) (look up reflectivity with `albedo_of`) and unit surface normal (R, 3)."""
        import open3d as o3d

        n = len(rays)
        if self.empty:
            return (np.full(n, np.inf, np.float32), np.zeros(n, np.int64),
                    np.zeros((n, 3), np.float32))
        out = self.scene.cast_rays(o3d.core.Tensor(np.ascontiguousarray(rays)))
        return (out["t_hit"].numpy().copy(), out["geometry_ids"].numpy().astype(np.int64),
                out["primitive_normals"].numpy().copy())

    def albedo_of(self, geometry_ids: np.ndarray) -> np.ndarray:
        """Reflectivity of hit geometry ids (valid ids only)."""
        return self._lut[np.clip(geometry_ids, 0, len(self._lut) - 1)]


def dynamic_ray_mask(pose: np.ndarray, lidar: LidarModel, centers_xy: np.ndarray,
                     radii: np.ndarray) -> np.ndarray:
    """Rays (azimuth-major, as LidarModel.directions) whose azimuth can see one of the dynamic
    objects bounded by vertical cylinders (centres (K, 2) world, radii (K,) m)."""
    steps = lidar.azimuth_steps
    if len(centers_xy) == 0:
        return np.zeros(steps * lidar.beams, dtype=bool)
    d = np.asarray(centers_xy) - pose[:2, 3]
    heading = yaw_of(pose)
    dist = np.linalg.norm(d, axis=1)
    center_az = np.arctan2(d[:, 1], d[:, 0]) - heading
    half = np.where(dist > radii, np.arcsin(np.clip(radii / np.maximum(dist, 1e-9), 0, 1)), np.pi)
    half = half + 0.05  # margin for roll/pitch and the azimuth grid
    az = np.linspace(0.0, 2 * np.pi, steps, endpoint=False)
    diff = np.abs((az[None, :] - center_az[:, None] + np.pi) % (2 * np.pi) - np.pi)
    columns = (diff <= half[:, None]).any(axis=0)
    return np.repeat(columns, lidar.beams)


def simulate_scan(pose: np.ndarray, lidar: LidarModel, directions: np.ndarray,
                  scenes: list[MeshScene], effects: ScanEffects, rng: np.random.Generator,
                  dynamic: MeshScene | None = None, dynamic_rays: np.ndarray | None = None) -> np.ndarray:
    """One scan from sensor pose T_world_sensor (4x4) into the union of `scenes` (nearest hit wins),
    plus `dynamic` cast only along the rays selected by the boolean mask `dynamic_rays`.

    Returns float32 (N, 4) points in the sensor frame (x, y, z m; intensity in [0, 1]); rays that
    miss, fall outside [min_range_m, max_range_m], graze a surface or drop out are left out."""
    world_dirs = (directions @ pose[:3, :3].T).astype(np.float32)
    points, _ = _cast_scan(np.broadcast_to(pose[:3, 3], world_dirs.shape), world_dirs, lidar, directions,
                           scenes, effects, rng, dynamic, dynamic_rays)
    return points


def simulate_sweep(column_poses: np.ndarray, column_times: np.ndarray, lidar: LidarModel,
                   directions: np.ndarray, scenes: list[MeshScene], effects: ScanEffects,
                   rng: np.random.Generator, dynamic: MeshScene | None = None,
                   dynamic_rays: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A rolling-shutter scan: azimuth column c (of lidar.azimuth_steps) is cast from T_world_sensor
    `column_poses[c]` ((steps, 4, 4)) at time `column_times[c]` (s, relative to the scan stamp).
    Returns points float32 (N, 4) in each column's own sensor frame, as `simulate_scan`, and their
    times (N,) float64 s."""
    beams = lidar.beams
    rotations = np.repeat(column_poses[:, :3, :3], beams, axis=0)  # azimuth-major, as `directions`
    world_dirs = np.einsum("rij,rj->ri", rotations, directions).astype(np.float32)
    origins = np.repeat(column_poses[:, :3, 3], beams, axis=0)
    points, hit = _cast_scan(origins, world_dirs, lidar, directions, scenes, effects, rng, dynamic, dynamic_rays)
    return points, np.asarray(column_times, dtype=np.float64)[hit // beams]


def _cast_scan(origins: np.ndarray, world_dirs: np.ndarray, lidar: LidarModel, directions: np.ndarray,
               scenes: list[MeshScene], effects: ScanEffects, rng: np.random.Generator,
               dynamic: MeshScene | None, dynamic_rays: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Cast rays (origins (R, 3), unit world directions (R, 3) float32); points (N, 4) in the sensor
    frame (from the sensor-frame `directions`) and the indices (N,) of the rays they came from."""
    rays = np.empty((len(directions), 6), dtype=np.float32)
    rays[:, :3] = origins
    rays[:, 3:] = world_dirs
    best_t, ids, best_normal = scenes[0].cast(rays)
    source = np.zeros(len(rays), dtype=np.int8)
    extra = [(s, None) for s in scenes[1:]]
    if dynamic is not None and not dynamic.empty:
        sel = np.nonzero(dynamic_rays)[0] if dynamic_rays is not None else None
        extra.append((dynamic, sel))
    all_scenes = [scenes[0]] + [s for s, _ in extra]
    for number, (scene, sel) in enumerate(extra, start=1):
        t_hit, hit_ids, normal = scene.cast(rays if sel is None else rays[sel])
        idx = np.arange(len(rays)) if sel is None else sel
        closer = t_hit < best_t[idx]
        chosen = idx[closer]
        best_t[chosen] = t_hit[closer]
        ids[chosen] = hit_ids[closer]
        best_normal[chosen] = normal[closer]
        source[chosen] = number
    hit = np.nonzero(np.isfinite(best_t) & (best_t >= lidar.min_range_m) & (best_t <= lidar.max_range_m))[0]
    cos_incidence = np.abs(np.einsum("ij,ij->i", best_normal[hit], world_dirs[hit]))
    keep = cos_incidence > 0.02
    if effects.dropout > 0:
        keep &= rng.random(len(hit)) >= effects.dropout
    hit, cos_incidence = hit[keep], cos_incidence[keep]
    r = best_t[hit]
    if effects.range_noise_m > 0:
        r = r + rng.normal(0.0, effects.range_noise_m, size=r.shape).astype(np.float32)
    out = np.empty((len(hit), 4), dtype=np.float32)
    out[:, :3] = directions[hit] * r[:, None]
    albedo = np.empty(len(hit), dtype=np.float32)
    for number, scene in enumerate(all_scenes):
        mine = source[hit] == number
        albedo[mine] = scene.albedo_of(ids[hit[mine]])
    intensity = albedo * (0.3 + 0.7 * cos_incidence) * np.exp(-r / 150.0)
    out[:, 3] = np.clip(intensity + rng.normal(0.0, 0.02, size=r.shape), 0.0, 1.0)
    return out, hit
