"""locbench config models of the PointLoc family: `pointloc.config.PointLocConfig` fields as a
locbench StrictModel (unknown keys rejected), one subclass per registered method whose defaults
differ. No torch import here."""

from __future__ import annotations

from typing import Literal

from locbench.config import StrictModel
from pointloc.config import Architecture, PointLocConfig


class PointLocMethodConfig(PointLocConfig, StrictModel):
    """`pointloc`: the CPU-sized default (configs/localizers/pointloc.yaml explains the choice)."""

    def to_pointloc(self) -> PointLocConfig:
        return PointLocConfig(**self.model_dump())


class PointLocNoAttentionConfig(PointLocMethodConfig):
    """Ablation: no self-attention mask (paper: 'w/o SA')."""

    attention: bool = False


class PointLoc4096Config(PointLocMethodConfig):
    """Ablation: 4,096 input points, same network (paper: '4096 Points')."""

    num_points: int = 4096


class PointLocTwoFcConfig(PointLocMethodConfig):
    """Ablation: two FC layers regress the 6-DoF pose jointly (paper: 'Pose Regressor')."""

    regressor: Literal["four-fc", "two-fc"] = "two-fc"


class PointLocPaperConfig(PointLocMethodConfig):
    """The paper's numbers (configs/pointloc/paper.yaml): N = 20,480, SA 2048/1024/512/256 with
    radii 0.2/0.4/0.8/1.2 m, batch 32, 100 epochs, constant lr, fp32. Hours per epoch on CPU."""

    num_points: int = 20480
    sa_centres: list[int] = [2048, 1024, 512, 256]
    sa_radii: list[float] | Literal["auto"] = [0.2, 0.4, 0.8, 1.2]
    sa_samples: list[int] = [64, 32, 16, 16]
    epochs: int = 100
    batch_size: int = 32
    learning_rate: float = 1e-3
    lr_schedule: Literal["constant", "cosine"] = "constant"
    precision: Literal["fp32", "bf16"] = "fp32"
    max_train_seconds: float | None = None
    yaw_augmentation_deg: float | Literal["auto"] = 0.0
    gamma0: float = -3.0


class DcpPointNetConfig(PointLocMethodConfig):
    """DCP's PointNet embedding (3-64-64-64-128-512, max-pooled) + PointLoc's FC and regressor."""

    architecture: Architecture = "dcp-pointnet"


class DcpDgcnnConfig(PointLocMethodConfig):
    """DCP's DGCNN embedding (4 EdgeConv, k = 20, dynamic graph) + PointLoc's FC and regressor.
    1,024 points (DCP's own size): the dynamic kNN graph is O(N^2) per layer."""

    architecture: Architecture = "dcp-dgcnn"
    num_points: int = 1024


# method name -> (config model, description)
METHODS: dict[str, tuple[type[PointLocMethodConfig], str]] = {
    "pointloc": (PointLocMethodConfig,
                 "PointLoc deep pose regression (PointNet++ SA + self-attention), CPU-sized"),
    "pointloc-no-attention": (PointLocNoAttentionConfig, "PointLoc ablation without self-attention"),
    "pointloc-4096": (PointLoc4096Config, "PointLoc ablation with 4,096 input points"),
    "pointloc-two-fc": (PointLocTwoFcConfig, "PointLoc ablation with a two-FC pose regressor"),
    "pointloc-paper": (PointLocPaperConfig, "PointLoc with the paper's configuration (GPU-sized)"),
    "dcp-pointnet": (DcpPointNetConfig, "DCP PointNet features + PointLoc pose regressor"),
    "dcp-dgcnn": (DcpDgcnnConfig, "DCP DGCNN features + PointLoc pose regressor"),
}
