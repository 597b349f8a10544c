"""PointLoc configuration: architecture and training in one flat, strict pydantic model.

Lengths are metres, angles radians. The defaults are the CPU-sized configuration the locbench
method `pointloc` uses (see configs/localizers/pointloc.yaml for why); `paper_config()` gives the
paper's numbers (configs/pointloc/paper.yaml).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from pointloc.errors import PointLocConfigError

Architecture = Literal["pointloc", "dcp-pointnet", "dcp-dgcnn"]


class PointLocConfig(BaseModel):
    """Everything that defines a PointLoc model and its training run."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)

    # -- network ----------------------------------------------------------------------------------
    architecture: Architecture = Field(
        "pointloc", description="feature extractor: PointLoc's SA encoder, or DCP's PointNet/DGCNN")
    num_points: int = Field(8192, ge=16, description="points sampled from each scan (paper 20,480)")
    sa_centres: list[int] = Field([128, 64, 32, 16], min_length=1,
                                  description="FPS centres per set-abstraction layer")
    sa_radii: list[float] | Literal["auto"] = Field(
        "auto", description="ball-query radius per SA layer, metres (times radius_scale); "
                            "'auto': per layer, the median distance from an FPS centre to its "
                            "K-th nearest point of the layer below on training scans (a typical "
                            "ball then holds K distinct points), fixed at fit time")
    radius_scale: float = Field(1.0, gt=0.0, description="factor on sa_radii")
    sa_samples: list[int] = Field([32, 16, 16, 16], min_length=1,
                                  description="points grouped per centre per SA layer")
    sa_mlps: list[list[int]] = Field([[64, 64, 128], [128, 128, 256], [128, 128, 256],
                                      [128, 128, 256]], min_length=1,
                                     description="output widths of each SA layer's shared MLP "
                                                 "(input width is previous width + 3 xyz)")
    normalize_group_xyz: bool = Field(True, description="divide grouped offsets by the radius")
    attention: bool = Field(True, description="self-attention mask on the SA4 features")
    ga_mlp: list[int] = Field([256, 512, 1024], min_length=1,
                              description="group-all shared MLP output widths (input: C4 + 3)")
    feature_dim: int = Field(1024, ge=1, description="FC after the group-all max pooling")
    regressor: Literal["four-fc", "two-fc"] = Field(
        "four-fc", description="two 4-FC branches (paper) or the ablation's two FC layers")
    regressor_hidden: list[int] = Field([512, 128, 64], min_length=1,
                                        description="hidden widths of each 4-FC branch")
    leaky_relu_slope: float = Field(0.2, ge=0.0)
    dcp_embedding_dim: int = Field(512, ge=1, description="DCP PointNet/DGCNN embedding width")
    dgcnn_k: int = Field(20, ge=1, description="neighbours of DGCNN's dynamic kNN graph")

    # -- data -------------------------------------------------------------------------------------
    standardize_translation: bool = Field(
        True, description="regress (t - mean) / std of the training translations")
    resample_each_epoch: bool = Field(
        True, description="draw a fresh random subset of num_points per scan every epoch")
    jitter_m: float = Field(0.0, ge=0.0, description="std of Gaussian point jitter in training, m")
    yaw_augmentation_deg: float | Literal["auto"] = Field(
        "auto",
        description="training augmentation: turn each scan by a random yaw in +-this about the "
                    "sensor z axis and its label pose by the inverse (what a 360-degree sensor at "
                    "the same place would see when turned); 0 = off; 'auto': 180 indoors (robots "
                    "turn in place), 0 otherwise (vehicles keep to the road's heading)")
    max_train_scans: int | None = Field(None, ge=1, description="cap (uniform stride) on scans")
    pool_factor: float = Field(2.0, ge=1.0, description="points kept per training scan, "
                                                        "as a multiple of num_points (resampling pool)")
    geometry_backend: Literal["auto", "torch", "open3d"] = "auto"

    # -- optimisation -------------------------------------------------------------------------------
    epochs: int = Field(24, ge=1)
    batch_size: int = Field(16, ge=1)
    learning_rate: float = Field(2e-4, gt=0.0)
    adam_betas: tuple[float, float] = (0.9, 0.999)
    weight_decay: float = Field(0.0, ge=0.0)
    lr_schedule: Literal["constant", "cosine"] = "cosine"
    beta0: float = Field(0.0, description="initial translation loss weight (learnable)")
    gamma0: float = Field(0.0, description="initial rotation loss weight (learnable; paper -3)")
    learn_loss_weights: bool = True
    grad_clip_norm: float | None = Field(None, gt=0.0)
    max_train_seconds: float | None = Field(
        1200.0, gt=0.0, description="stop after the epoch that crosses this wall-clock budget "
                                  "(a safety cap; the selected model is the best validated one)")
    validate_every: int = Field(1, ge=1, description="epochs between validation passes")
    checkpoint_every: int = Field(1, ge=1, description="epochs between writes of last.pt")
    selection_statistic: Literal["auto", "mean", "median"] = Field(
        "auto", description="validation error statistic for model selection; 'auto': the "
                            "reporting convention (median indoors, mean outdoors; mean if unknown)")
    environment: Literal["unknown", "indoor", "outdoor"] = Field(
        "unknown", description="set by the locbench adapter from the dataset")
    seed: int = 0
    device: str = Field("auto", description="'auto' (CUDA when present), 'cpu', 'cuda', 'cuda:1'")
    precision: Literal["fp32", "bf16"] = Field(
        "bf16", description="autocast dtype for the network (bf16 uses AMX/tensor cores)")
    threads: int | None = Field(None, ge=1, description="torch intra-op threads (None: leave)")
    progress: bool = True

    @model_validator(mode="after")
    def _check_layers(self) -> PointLocConfig:
        n = len(self.sa_centres)
        radii = n if self.sa_radii == "auto" else len(self.sa_radii)
        if not (radii == len(self.sa_samples) == len(self.sa_mlps) == n):
            raise ValueError(f"sa_centres, sa_radii, sa_samples and sa_mlps need one entry per SA "
                             f"layer; got {n}, {radii}, {len(self.sa_samples)}, "
                             f"{len(self.sa_mlps)}")
        if self.architecture == "pointloc":
            previous = self.num_points
            for i, centres in enumerate(self.sa_centres):
                if centres > previous:
                    raise ValueError(f"SA{i + 1} samples {centres} centres from {previous} points")
                previous = centres
        if self.yaw_augmentation_deg != "auto" and not 0.0 <= self.yaw_augmentation_deg <= 180.0:
            raise ValueError("yaw_augmentation_deg must be 'auto' or within [0, 180]")
        if any(not widths for widths in self.sa_mlps):
            raise ValueError("every SA layer needs at least one MLP width")
        return self

    def layer_specs(self):
        """SA geometry with radii in metres (radius_scale applied; 'auto' radii must be resolved)."""
        from pointloc.ops import LayerSpec  # noqa: PLC0415 - keeps config import torch-free

        if self.sa_radii == "auto":
            raise PointLocConfigError("sa_radii 'auto' is resolved from training scans at fit "
                                      "time (pointloc.train.resolve_radii); give numbers to "
                                      "build a model without training data")
        return [LayerSpec(c, r * self.radius_scale, k)
                for c, r, k in zip(self.sa_centres, self.sa_radii, self.sa_samples)]


def paper_config(**overrides: Any) -> PointLocConfig:
    """The paper's configuration: N = 20,480, SA 2048/1024/512/256, radii 0.2/0.4/0.8/1.2 m,
    64/32/16/16 samples, batch 32, 100 epochs, constant lr 1e-3, fp32."""
    values: dict[str, Any] = dict(
        num_points=20480, sa_centres=[2048, 1024, 512, 256], sa_radii=[0.2, 0.4, 0.8, 1.2],
        sa_samples=[64, 32, 16, 16], radius_scale=1.0, resample_each_epoch=True, gamma0=-3.0,
        epochs=100, batch_size=32, learning_rate=1e-3, lr_schedule="constant", precision="fp32",
        max_train_seconds=None, yaw_augmentation_deg=0.0)
    values.update(overrides)
    return PointLocConfig(**values)


def tiny_config(**overrides: Any) -> PointLocConfig:
    """A seconds-sized network for tests: 256 points, 3 small SA layers, narrow MLPs."""
    values: dict[str, Any] = dict(
        num_points=256, sa_centres=[64, 32, 16], sa_radii=[0.4, 0.8, 1.6], radius_scale=1.0,
        sa_samples=[8, 8, 8],
        sa_mlps=[[16, 16, 32], [32, 32], [32, 32]], ga_mlp=[32, 64], feature_dim=64,
        regressor_hidden=[64, 32, 16], dcp_embedding_dim=32, dgcnn_k=8, epochs=2, batch_size=4,
        precision="fp32", progress=False, lr_schedule="constant", geometry_backend="torch",
        max_train_seconds=None, yaw_augmentation_deg=0.0)
    values.update(overrides)
    return PointLocConfig(**values)


def load_config(path: str | Path | None = None, **overrides: Any) -> PointLocConfig:
    """Read a YAML config (safe_load) and apply overrides; raises PointLocConfigError."""
    import yaml  # noqa: PLC0415

    values: dict[str, Any] = {}
    if path is not None:
        try:
            values = yaml.safe_load(Path(path).read_text()) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise PointLocConfigError(f"{path}: cannot read config: {exc}") from exc
        if not isinstance(values, dict):
            raise PointLocConfigError(f"{path}: the top level must be a mapping")
    values.update(overrides)
    try:
        return PointLocConfig(**values)
    except ValidationError as exc:
        raise PointLocConfigError(f"{path or 'config'}: {exc}") from None
