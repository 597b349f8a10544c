"""Rendering trajectories into the plain-folder layout (scans .bin, poses.txt, times.txt; with a
rolling-shutter sweep, scans are .npy records with per-point time, see `write_scan_file`)."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from locbench.datasets.common import write_times
from locbench.posefiles import write_kitti_poses
from locbench.datasets.folder import write_scan_file
from locbench.geometry import xyzrpy_to_matrix
from locbench.sim.lidar import LidarModel, MeshScene, ScanEffects, dynamic_ray_mask, simulate_scan, simulate_sweep


def render_sequence(folder: Path, poses: np.ndarray, times: np.ndarray, lidar: LidarModel,
                    static_scenes: list[MeshScene],
                    dynamic_meshes: Callable[[int], tuple[dict[str, tuple[np.ndarray, np.ndarray]],
                                                          np.ndarray, np.ndarray]],
                    dynamic_albedo: dict[str, float], effects: ScanEffects,
                    rng: np.random.Generator, on_scan: Callable[[], None] | None = None,
                    sweep_period_s: float | None = None) -> list[int]:
    """Cast one scan per pose (T_world_sensor, (M, 4, 4)) and write `folder/NNNNNN.bin` (float32
    N x 4 rows), poses.txt (KITTI 3x4) and times.txt (s). `dynamic_meshes(k)` gives the moving
    objects at frame k: (meshes by class, bounding-circle centres (K, 2), radii (K,)), used to cast
    only the rays that can reach them. Returns the number of points of each scan.

    With `sweep_period_s`, each scan is a rolling-shutter sweep that starts at the frame's stamp
    (its ground-truth pose) and turns once in sweep_period_s: azimuth column c fires at
    c / azimuth_steps * sweep_period_s from the pose moved along the trajectory (constant velocity
    between frames, see `sweep_poses`); scans are written as `NNNNNN.npy` with per-point time."""
    folder.mkdir(parents=True, exist_ok=True)
    directions = lidar.directions()
    counts = []
    column_times = None if sweep_period_s is None else \
        np.arange(lidar.azimuth_steps) / lidar.azimuth_steps * float(sweep_period_s)
    for k, pose in enumerate(poses):
        meshes, centers, radii = dynamic_meshes(k)
        scene = MeshScene(meshes, dynamic_albedo) if meshes else None
        mask = dynamic_ray_mask(pose, lidar, centers, radii) if meshes else None
        if column_times is None:
            points = simulate_scan(pose, lidar, directions, static_scenes, effects, rng, scene, mask)
            points.astype("<f4").tofile(folder / f"{k:06d}.bin")
        else:
            columns = sweep_poses(poses, times, k, column_times)
            points, point_times = simulate_sweep(columns, column_times, lidar, directions, static_scenes,
                                                 effects, rng, scene, mask)
            write_scan_file(folder / f"{k:06d}", points, point_times)
        counts.append(len(points))
        if on_scan is not None:
            on_scan()
    write_kitti_poses(folder / "poses.txt", poses)
    write_times(folder / "times.txt", times)
    return counts


def sweep_poses(poses: np.ndarray, times: np.ndarray, k: int, offsets_s: np.ndarray) -> np.ndarray:
    """T_world_sensor (len(offsets_s), 4, 4) at times[k] + offsets_s: constant velocity from frame k
    towards frame k + 1 (from k - 1 through k for the last frame; standing still for a single frame)."""
    from locbench.deskew import interpolate_motion, neighbour_motion

    delta, interval_s = neighbour_motion(poses, times, k)
    if interval_s <= 0:
        return np.repeat(poses[k][None], len(offsets_s), axis=0)
    return poses[k][None] @ interpolate_motion(delta, np.asarray(offsets_s) / interval_s)


def pose_matrix(x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> np.ndarray:
    """T_world_sensor from position (m) and roll/pitch/yaw (rad), R = Rz(yaw) Ry(pitch) Rx(roll).

    Kept for plugins written against 0.1; new code calls locbench.geometry.xyzrpy_to_matrix."""
    return xyzrpy_to_matrix((x, y, z, roll, pitch, yaw))


def smooth_noise(rng: np.random.Generator, s: np.ndarray, amplitude: float,
                 wavelengths: tuple[float, float]) -> np.ndarray:
    """A smooth random function of arc length s (sum of 3 sinusoids), values within +-amplitude."""
    out = np.zeros_like(s, dtype=np.float64)
    for _ in range(3):
        wl = rng.uniform(*wavelengths)
        out += np.sin(2 * np.pi * s / wl + rng.uniform(0, 2 * np.pi)) * rng.uniform(0.5, 1.0)
    return out * amplitude / 3.0
