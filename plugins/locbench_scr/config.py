"""Config of the `scr` method (a locbench StrictModel: unknown keys rejected). No torch here.

Fields set to 'auto' resolve from the dataset's environment (`resolve_environment`): a town
(outdoor, ~100 m range) and a room (indoor, a few metres) need different grid cells, height
slices, augmentation and inlier thresholds.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from locbench.config import StrictModel

# environment -> values of the 'auto' fields
ENVIRONMENT_DEFAULTS: dict[str, dict[str, object]] = {
    "outdoor": {"cell_m": 1.0, "height_range_m": (-2.6, 5.4), "yaw_augmentation_deg": 10.0,
                "shift_augmentation_m": 3.0, "inlier_threshold_m": 3.0},
    "indoor": {"cell_m": 0.08, "height_range_m": (-0.8, 2.4), "yaw_augmentation_deg": 180.0,
               "shift_augmentation_m": 0.3, "inlier_threshold_m": 0.15},
}


class ScrConfig(StrictModel):
    """`scr`: the CPU-sized default (configs/localizers/scr.yaml mirrors it)."""

    # -- projection: a sensor-centred bird's-eye-view grid of grid_cells x grid_cells cells
    grid_cells: int = Field(128, ge=16, description="BEV cells per side (multiple of 16)")
    cell_m: float | Literal["auto"] = "auto"
    height_slices: int = Field(8, ge=1, description="occupancy planes between height_range_m")
    height_range_m: tuple[float, float] | Literal["auto"] = "auto"
    # -- network: residual 2D CNN, output stride 4 (one correspondence per 4 x 4 input cells)
    widths: tuple[int, int, int, int] = (32, 64, 128, 192)
    head_width: int = 96
    reliability: bool = Field(True, description="train and use the per-cell reliability output")
    # -- training
    epochs: int = Field(30, ge=1)
    batch_size: int = Field(16, ge=1)
    learning_rate: float = Field(1e-3, gt=0)
    weight_decay: float = Field(1e-4, ge=0)
    max_train_seconds: float | None = Field(480.0, gt=0)
    points_per_scan: int = Field(20000, ge=16, description="random pool kept per training scan")
    yaw_augmentation_deg: float | Literal["auto"] = "auto"
    shift_augmentation_m: float | Literal["auto"] = "auto"
    keep_points_min: float = Field(0.5, gt=0, le=1, description="each training sample keeps a "
                                   "random share in [keep_points_min, 1] of its points")
    max_validation_scans: int = Field(96, ge=1, description="evenly spaced validation scans per epoch")
    checkpoint_every: int = Field(1, ge=1)
    # -- pose solver
    ransac_hypotheses: int = Field(256, ge=1)
    inlier_threshold_m: float | Literal["auto"] = "auto"
    refinement_steps: int = Field(2, ge=0, description="re-score and refit rounds after RANSAC")
    min_correspondences: int = Field(6, ge=3)
    # -- runtime
    environment: Literal["auto", "indoor", "outdoor"] = "auto"
    seed: int = 0
    device: str = "auto"
    threads: int | None = None
    progress: bool = True

    def resolve_environment(self, environment: str) -> ScrConfig:
        """A copy with every 'auto' field set for `environment` ('indoor' or 'outdoor'; anything
        else is treated as outdoor) and `environment` fixed."""
        env = self.environment if self.environment != "auto" else (
            "indoor" if environment == "indoor" else "outdoor")
        defaults = ENVIRONMENT_DEFAULTS[env]
        update = {key: value for key, value in defaults.items() if getattr(self, key) == "auto"}
        return self.model_copy(update={**update, "environment": env})


class ScrUniformConfig(ScrConfig):
    """Ablation `scr-uniform`: no reliability output; RANSAC weighs every cell alike."""

    reliability: bool = False


METHODS: dict[str, tuple[type[ScrConfig], str]] = {
    "scr": (ScrConfig, "LiDAR scene-coordinate regression: BEV 2D CNN + weighted RANSAC/Kabsch"),
    "scr-uniform": (ScrUniformConfig, "scr ablation without the reliability weighting"),
}
