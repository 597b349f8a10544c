"""Config models of the KISS-ICP + GTSAM localizers (pydantic only; safe to import anywhere).

Distances in metres, angles in degrees, unless a name says otherwise. Fields left at None are chosen
at fit time from the dataset's environment (`ENVIRONMENT_DEFAULTS`) and stored with the state.
"""

from __future__ import annotations

from typing import Any

from pydantic import Field

from locbench.config import StrictModel
from locbench.environments import environment_defaults

# Outdoors 1.5 m voxels rather than KISS-ICP's max_range / 100 = 1.0 m: on synthetic-town default
# (51k-point 32-beam scans) registration cost halved with equal odometry ATE (2.1 vs 2.2 m over 120
# frames) and kiss's mean error went 0.072 -> 0.059 m (with fix_sigma_rotation_deg 1.0 -> 0.3).
ENVIRONMENT_DEFAULTS: dict[str, dict[str, float]] = {
    "outdoor": {"max_range_m": 100.0, "min_range_m": 1.0, "voxel_size_m": 1.5},
    "indoor": {"max_range_m": 20.0, "min_range_m": 0.1, "voxel_size_m": 0.1},
}


class KissConfig(StrictModel):
    """KISS-ICP odometry + iSAM2 pose graph with robust absolute fixes from a global localizer."""

    max_range_m: float | None = Field(None, gt=0)
    min_range_m: float | None = Field(None, ge=0)
    voxel_size_m: float | None = Field(None, gt=0, description="KISS-ICP local-map voxel size")
    max_num_threads: int = Field(1, ge=0, description="KISS-ICP threads (0: all); the first "
                                 "instance's value holds for the whole process")
    fixes: bool = Field(True, description="False: odometry only, anchored by one initial fix")
    fix_every_frames: int = Field(10, ge=1, description="ask the global localizer every k frames")
    fix_when_position_std_m: float | None = Field(
        0.5, gt=0, description="ask sooner when the marginal position std of the current pose "
        "exceeds this; None: never")
    global_method: str = Field("icp", description="registry name of the global (fix) localizer")
    global_config: dict[str, Any] = Field(default_factory=dict)
    fix_min_fitness: float = Field(0.5, ge=0, le=1, description="ignore fixes whose reported "
                                   "fitness is lower (or that are marked not converged)")
    odometry_sigma_translation_m: float = Field(0.05, gt=0, description="per frame, plus "
                                                "odometry_sigma_fraction x the frame's motion")
    odometry_sigma_fraction: float = Field(0.05, ge=0, description="translation sigma per metre moved")
    odometry_sigma_rotation_deg: float = Field(0.2, gt=0, description="per frame")
    fix_sigma_translation_m: float = Field(0.2, gt=0)
    fix_sigma_rotation_deg: float = Field(0.3, gt=0, description="converged ICP fixes are within "
                                          "0.01 deg; 1.0 left a 0.6 deg median rotation error")
    fix_gate_m: float = Field(2.0, gt=0, description="a fix farther than this from the current "
                              "estimate is held as suspect, not added")
    fix_gate_deg: float = Field(5.0, gt=0)
    fix_consistency_m: float = Field(1.0, gt=0, description="two suspect fixes whose relative motion "
                                     "agrees with odometry within this re-anchor the graph")
    fix_consistency_deg: float = Field(3.0, gt=0)
    bootstrap_fixes: int = Field(2, ge=0, description="extra fixes on the frames right after the "
                                 "anchor, so a stuck start of the odometry is caught at once")
    huber_k: float | None = Field(1.345, gt=0, description="Huber threshold (whitened); None: Gaussian")
    deskew: bool = Field(True, description="when scans carry per-point times, deskew them with "
                         "KISS-ICP's constant-velocity deskewing")
    deskew_baseline_frames: int = Field(5, ge=1, description="the deskewing velocity is the odometry's "
                                        "mean motion over this many frames (over one frame, odometry "
                                        "errors feed back through the deskewing)")

    def resolved(self, environment: str) -> dict[str, float]:
        """max_range_m, min_range_m, voxel_size_m with None replaced by the environment default."""
        return environment_defaults(self, ENVIRONMENT_DEFAULTS, environment)


class KissOdometryConfig(KissConfig):
    """KISS-ICP odometry alone, anchored in the map by the global localizer's first fix."""

    fixes: bool = Field(False, description="False: odometry only, anchored by one initial fix")
