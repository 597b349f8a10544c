"""Config models of the retrieval localizers (numpy/pydantic only; YAML mirrors in configs/localizers/)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from locbench.config import StrictModel

SearchBackend = Literal["auto", "brute", "cKDTree", "sklearn-kdtree"]
PoseFrom = Literal["top1", "weighted_topk"]


class ScanContextConfig(StrictModel):
    """Scan Context (Kim & Kim, IROS 2018): training-free polar height descriptor.

    The polar grid covers 0 .. max_range_m around the sensor in the sensor's xy plane; a cell holds
    the highest point's z + sensor_height_m (m, clipped at 0; 0 = empty)."""

    num_rings: int = Field(20, ge=2, description="radial bins")
    num_sectors: int = Field(60, ge=4, description="azimuth bins; yaw resolution 360/num_sectors deg")
    max_range_m: float | None = Field(
        None, gt=0, description="grid radius (m); null: 80 m (published) outdoors, indoors the 99th percentile "
                                "of map points' horizontal range")
    sensor_height_m: float = Field(2.0, ge=0, description="added to z so that ground cells are > 0")
    ring_key_candidates: int = Field(10, ge=1, description="least ring-key KD-tree neighbours "
                                     "re-ranked by Scan Context distance (the pool grows to the "
                                     "candidate count recall needs: max(25, 1 % of the map))")
    yaw_refinement: bool = Field(True, description="parabolic sub-sector refinement of the yaw")
    pose_from: PoseFrom = "top1"
    combine_k: int = Field(3, ge=1, description="candidates combined when pose_from=weighted_topk")
    min_points_in_range: int = Field(10, ge=1, description="fewer points than this: LocalizerError")
    search_backend: SearchBackend = "auto"


class VladConfig(StrictModel):
    """PointNetVLAD (Uy & Lee, CVPR 2018): PointNet -> NetVLAD -> FC -> context gating -> L2 norm,
    trained with the lazy quadruplet loss on the map sequences (see vlad.py)."""

    # model
    num_points: int = Field(4096, ge=64, description="points sampled per scan (paper baseline ran 8192)")
    max_range_m: float | None = Field(
        None, gt=0, description="drop points farther than this (m) before sampling, and divide "
                                "coordinates by it; null: 80 m outdoors, indoors the 99th percentile "
                                "of map points' range")
    feature_dim: int = Field(1024, ge=8, description="PointNet per-point feature size")
    num_clusters: int = Field(64, ge=2)
    output_dim: int = Field(256, ge=8)
    input_transform: bool = Field(True, description="PointNet 3x3 input T-Net")
    feature_transform: bool = Field(False, description="PointNet 64x64 feature T-Net")
    context_gating: bool = True
    # training
    positive_radius_m: float | None = Field(None, gt=0, description="null: dataset's positive radius "
                                                                    "or 10 m outdoors, scaled indoors")
    negative_radius_m: float | None = Field(None, gt=0, description="null: dataset's negative radius "
                                                                    "or 25 m outdoors, scaled indoors")
    margin_negative: float = Field(0.5, gt=0, description="lazy quadruplet margin alpha")
    margin_other_negative: float = Field(0.2, gt=0, description="lazy quadruplet margin beta")
    places_per_batch: int = Field(6, ge=2, description="distinct places per training batch")
    views_per_place: int = Field(2, ge=2, description="scans per place (from different traversals)")
    learning_rate: float = Field(1e-3, gt=0)
    weight_decay: float = Field(0.0, ge=0)
    max_steps: int = Field(2000, ge=0, description="optimizer steps at most")
    max_train_seconds: float = Field(300.0, gt=0, description="wall-clock training budget (s)")
    train_points: int | None = Field(1024, ge=64, description="points per scan while training (a "
                                                              "fresh subset of the num_points sample "
                                                              "each step); null: num_points")
    augment_yaw_deg: float = Field(0.0, ge=0, le=180, description="random yaw (+-deg) while training")
    mixed_precision: Literal["auto", "off", "bf16"] = Field(
        "auto", description="bf16 autocast (auto: on CUDA and on CPUs with AMX/avx512-bf16)")
    device: Literal["auto", "cpu", "cuda"] = "auto"
    threads: int | None = Field(None, ge=1, description="torch CPU threads; null: leave as is")
    embed_batch_size: int = Field(16, ge=1, description="scans per forward pass when embedding the map")
    # retrieval
    pose_from: PoseFrom = "top1"
    combine_k: int = Field(3, ge=1)
    search_backend: SearchBackend = "auto"
    seed: int | None = Field(None, description="null: the runner's seed")
