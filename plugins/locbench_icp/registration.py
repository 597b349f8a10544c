"""Adapter over small_gicp: the only module of `locbench_icp` that imports a native library.

Frames: the *target* is the map, in the world frame; the *source* is one scan, in the sensor frame.
Every transform here is T_world_sensor (T_target_source in small_gicp's words), a 4x4 float64
matrix. Distances are metres.

Why small_gicp (measured, see benchmarks/classical_icp.py and NOTES section 5): its target
structures (a KdTree with per-point covariances for GICP, Gaussian voxel maps for VGICP) are built
once, when the map is fitted or loaded, and reused for every scan; open3d's `registration_icp`
rebuilds the target KD-tree on every call (about 1 s against a city-block map).

Determinism: every call runs with the configured `num_threads`; 1 (the default of the plugins) is
bit-for-bit reproducible, since small_gicp's multi-threaded voxel sampling is not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import small_gicp
from scipy.spatial import cKDTree

REGISTRATION_TYPES = ("GICP", "VGICP")


@dataclass(frozen=True)
class Stage:
    """One pass of a coarse-to-fine schedule.

    voxel_m: leaf size of the Gaussian voxel map (VGICP only; ignored by GICP).
    max_correspondence_m: largest source-to-target distance paired up (metres).
    max_iterations: Gauss-Newton iterations of this pass.
    """

    voxel_m: float
    max_correspondence_m: float
    max_iterations: int


@dataclass(frozen=True)
class Alignment:
    """Outcome of aligning one scan to the map.

    T_world_sensor: the estimate (4x4). converged: small_gicp's convergence flag of the last stage.
    iterations: total iterations of all stages. inlier_ratio: share of the (downsampled) scan points
    whose nearest map point lies within `inlier_distance_m` after alignment (open3d's "fitness"),
    measured on a strided subset (MapRegistrar.score_points).
    inlier_rmse_m: RMS distance of those inliers. num_source_points: downsampled scan size.
    """

    T_world_sensor: np.ndarray
    converged: bool
    iterations: int
    inlier_ratio: float
    inlier_rmse_m: float
    num_source_points: int


def voxel_downsample(points: np.ndarray, voxel_m: float, num_threads: int = 1) -> np.ndarray:
    """Voxel-grid downsampling (one centroid per occupied voxel); (N, 3) float64 in, (M, 3) out."""
    xyz = np.ascontiguousarray(points[:, :3], dtype=np.float64)
    if len(xyz) == 0:
        return xyz
    cloud = small_gicp.voxelgrid_sampling(small_gicp.PointCloud(xyz), float(voxel_m), int(num_threads))
    return np.ascontiguousarray(cloud.points()[:, :3])


class MapRegistrar:
    """Scan-to-map registration against a fixed map whose search structures are built once.

    map_points_world: (M, 3) map points in the world frame, already voxelised.
    registration_type: "GICP" (KdTree + per-point covariances) or "VGICP" (one Gaussian voxel map
    per stage voxel size).
    """

    def __init__(self, map_points_world: np.ndarray, *, registration_type: str, stages: list[Stage],
                 covariance_neighbors: int = 10, num_threads: int = 1, score_points: int = 2000):
        if registration_type not in REGISTRATION_TYPES:
            raise ValueError(f"registration_type must be one of {REGISTRATION_TYPES}, got {registration_type!r}")
        xyz = np.ascontiguousarray(map_points_world[:, :3], dtype=np.float64)
        self.registration_type = registration_type
        self.stages = list(stages)
        self.covariance_neighbors = int(covariance_neighbors)
        self.num_threads = int(num_threads)
        self.score_points = int(score_points)
        self._target = small_gicp.PointCloud(xyz)
        self._tree = small_gicp.KdTree(self._target, self.num_threads)
        # Fitness is scored with scipy's tree: its distance_upper_bound prunes the search, where an
        # unbounded nearest-neighbour search from a guess far off the map took seconds per scan.
        self._score_tree = cKDTree(xyz)
        self._voxel_maps: dict[float, small_gicp.GaussianVoxelMap] = {}
        # Both algorithms need per-point covariances of the target: a GaussianVoxelMap averages
        # the covariances of the points it is given, and a PointCloud built from an array leaves
        # them uninitialised (garbage memory: VGICP then returns NaN errors and 0 iterations).
        small_gicp.estimate_covariances(self._target, self._tree, self.covariance_neighbors,
                                        self.num_threads)
        if registration_type == "VGICP":
            for stage in self.stages:
                if stage.voxel_m not in self._voxel_maps:
                    voxel_map = small_gicp.GaussianVoxelMap(float(stage.voxel_m))
                    voxel_map.insert(self._target)
                    self._voxel_maps[stage.voxel_m] = voxel_map

    @property
    def num_map_points(self) -> int:
        return int(self._target.size())

    def prepare_scan(self, points_sensor: np.ndarray, voxel_m: float) -> small_gicp.PointCloud:
        """Downsample a scan (sensor frame) and estimate its point covariances (needed by (V)GICP)."""
        xyz = np.ascontiguousarray(points_sensor[:, :3], dtype=np.float64)
        cloud, tree = small_gicp.preprocess_points(xyz, float(voxel_m), self.covariance_neighbors, 1)
        return cloud

    def align(self, source: small_gicp.PointCloud, T_init: np.ndarray, *, stages: list[Stage] | None = None,
              inlier_distance_m: float) -> Alignment:
        """Refine T_init (T_world_sensor guess) through the stages; score the result on the map."""
        T = np.asarray(T_init, dtype=np.float64)
        iterations = 0
        converged = False
        for stage in stages if stages is not None else self.stages:
            if self.registration_type == "GICP":
                result = small_gicp.align(self._target, source, self._tree, T, registration_type="GICP",
                                          max_correspondence_distance=float(stage.max_correspondence_m),
                                          num_threads=self.num_threads,
                                          max_iterations=int(stage.max_iterations))
            else:
                result = small_gicp.align(self._voxel_maps[stage.voxel_m], source, T,
                                          max_correspondence_distance=float(stage.max_correspondence_m),
                                          num_threads=self.num_threads,
                                          max_iterations=int(stage.max_iterations))
            T = np.array(result.T_target_source, dtype=np.float64)
            iterations += int(result.iterations)
            converged = bool(result.converged)
        ratio, rmse = self.score(source, T, inlier_distance_m)
        return Alignment(T, converged, iterations, ratio, rmse, int(source.size()))

    def score(self, source: small_gicp.PointCloud, T_world_sensor: np.ndarray,
              inlier_distance_m: float) -> tuple[float, float]:
        """(inlier ratio, inlier RMSE in m) of the source under T_world_sensor, by nearest map point,
        on at most `score_points` evenly strided source points (the search costs ~1 us a point)."""
        src = source.points()[:, :3]
        if len(src) > self.score_points:
            src = src[:: int(np.ceil(len(src) / self.score_points))]
        world = src @ T_world_sensor[:3, :3].T + T_world_sensor[:3, 3]
        dists, _ = self._score_tree.query(world, k=1, distance_upper_bound=inlier_distance_m)
        inliers = np.isfinite(dists)
        count = int(inliers.sum())
        if len(dists) == 0 or count == 0:
            return 0.0, float("inf")
        return count / len(dists), float(np.sqrt(np.mean(dists[inliers] ** 2)))
