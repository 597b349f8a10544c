"""Config models of the ICP localizers (pydantic only; safe to import anywhere).

Distances are metres, angles degrees unless a name says otherwise. Resolution fields left at None
are chosen at fit time from the dataset's environment (see `ENVIRONMENT_DEFAULTS`) and stored with
the fitted state, so one config runs on a city loop and in a 5 m room.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from locbench.config import StrictModel
from locbench.environments import environment_defaults


class StageConfig(StrictModel):
    """One coarse-to-fine ICP pass; the lengths are multiples of the resolved `scan_voxel_m`."""

    voxel_scale: float = Field(2.0, gt=0, description="VGICP voxel size / scan_voxel_m")
    max_correspondence_scale: float = Field(4.0, gt=0, description="max pairing distance / scan_voxel_m")
    max_iterations: int = Field(20, ge=1)


# Outdoor: 32-beam city scans, metres of structure; indoor: a few-metre room, centimetres.
ENVIRONMENT_DEFAULTS: dict[str, dict[str, float]] = {
    # 0.75 m scan voxels: 25 ms instead of 33 ms CPU per tracked 51k-point scan, 3 mm instead of
    # 1.5 mm median error (benchmarks/classical_speed.py --scan-voxel).
    "outdoor": {"map_voxel_m": 0.25, "scan_voxel_m": 0.75, "max_range_m": 80.0},
    # Indoors 0.06 m scan voxels left ICP's basin of convergence too small for Scan Context's
    # candidates (70 % of synthetic-room quick frames within 0.5 m / 2 deg vs 89 % at 0.1 m).
    "indoor": {"map_voxel_m": 0.05, "scan_voxel_m": 0.1, "max_range_m": 15.0},
}


def default_stages() -> list[StageConfig]:
    # Coarse (2 m voxels, 4 m pairing at the outdoor 0.5 m scan voxel) to reach the basin from a
    # retrieval candidate metres off, then 1 m voxels: on synthetic-town default scans a final
    # 0.5 m-voxel pass cost 1.5x as much for 3.3 -> 1.4 mm median error (benchmarks/classical_speed.py).
    return [
        StageConfig(voxel_scale=4.0, max_correspondence_scale=8.0, max_iterations=15),
        StageConfig(voxel_scale=2.0, max_correspondence_scale=2.0, max_iterations=20),
    ]


def default_tracking_stages() -> list[StageConfig]:
    # A constant-velocity prediction can be metres off in a turn at 5 m per frame: keep a coarse
    # first pass with a wide pairing distance (a narrow one converged to wrong minima with a
    # fitness that looked fine).
    return [
        StageConfig(voxel_scale=4.0, max_correspondence_scale=6.0, max_iterations=10),
        StageConfig(voxel_scale=2.0, max_correspondence_scale=2.0, max_iterations=20),
    ]


class IcpConfig(StrictModel):
    """Single-shot scan-to-map ICP seeded by a retrieval localizer's candidate poses."""

    registration: Literal["VGICP", "GICP"] = Field(
        "VGICP", description="small_gicp algorithm; VGICP is the faster one (benchmarks/classical_icp.py)")
    map_voxel_m: float | None = Field(None, gt=0, description="map voxel size; None: from environment")
    scan_voxel_m: float | None = Field(None, gt=0, description="query scan voxel size; None: from environment")
    max_range_m: float | None = Field(None, gt=0, description="scan points farther than this are dropped")
    map_frame_stride: int = Field(1, ge=1, description="use every k-th map frame for the map")
    stages: list[StageConfig] = Field(default_factory=default_stages)
    covariance_neighbors: int = Field(10, ge=5, description="kNN of the point covariances (map and "
                                      "scans); 10 cost 25 % less scan preparation than 20 at equal error")
    score_points: int = Field(2000, ge=100, description="fitness is measured on at most this many "
                              "evenly strided scan points")
    inlier_scale: float = Field(1.0, gt=0, description="inlier distance / scan_voxel_m for the fitness")
    min_fitness: float = Field(0.5, ge=0, le=1, description="below this inlier ratio a frame is "
                               "marked not converged")
    accept_fitness: float | None = Field(0.9, ge=0, le=1, description="stop trying candidates once one "
                                         "reaches this inlier ratio; None: try all")
    reject_below_fitness: float | None = Field(None, ge=0, le=1, description="raise LocalizerError "
                                               "instead of answering when the best fitness is below")
    min_scan_points: int = Field(50, ge=3, description="fewer downsampled points: LocalizerError")
    retrieval_method: str = Field("scancontext", description="registry name of the guess provider")
    retrieval_config: dict[str, Any] = Field(default_factory=dict)
    num_candidates: int = Field(5, ge=1, description="retrieval candidates refined per frame")
    num_threads: int = Field(1, ge=1, description="small_gicp threads; 1 is deterministic")

    def resolved(self, environment: str) -> dict[str, float]:
        """map_voxel_m, scan_voxel_m, max_range_m with None replaced by the environment default."""
        return environment_defaults(self, ENVIRONMENT_DEFAULTS, environment)


class IcpTrackingConfig(IcpConfig):
    """Sequential ICP: previous estimate + constant velocity, global re-initialisation on low fitness."""

    tracking_stages: list[StageConfig] = Field(default_factory=default_tracking_stages)
    reinit_fitness: float = Field(0.8, ge=0, le=1, description="tracking result below this inlier "
                                  "ratio (or not converged) triggers a global re-initialisation")
    constant_velocity: bool = Field(True, description="predict with the last inter-frame motion")
    max_frame_motion_scale: float = Field(20.0, gt=0, description="an inter-frame motion longer "
                                          "than this x scan_voxel_m (a jump, a kidnapping) is not "
                                          "used as the velocity")
    deskew: bool = Field(True, description="when scans carry per-point times, move their points to "
                         "the scan stamp with the constant-velocity model before registering")
    deskew_baseline_frames: int = Field(5, ge=1, description="the deskewing velocity is the mean motion "
                                        "over this many past frames: over one frame, estimate errors feed "
                                        "back through the deskewing and grow (seen: 0.3 -> 4 m in 40 frames)")
