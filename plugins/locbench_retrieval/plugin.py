"""locbench built-in plugin: retrieval localizers `scancontext` and `vlad`.

Importing this module is cheap (numpy, pydantic): torch is imported only when a `vlad` localizer
is created."""

from __future__ import annotations

from locbench import hookimpl
from locbench_retrieval.config import ScanContextConfig, VladConfig

# The smallest vlad that still trains (for locbench.testing's contract checks): a few seconds.
VLAD_TEST_CONFIG = {"num_points": 256, "train_points": 128, "feature_dim": 32, "num_clusters": 8,
                    "output_dim": 16, "places_per_batch": 3, "views_per_place": 2, "max_steps": 3,
                    "embed_batch_size": 8, "input_transform": False}


def make_scancontext(config: ScanContextConfig):
    from locbench_retrieval.scancontext import ScanContextLocalizer

    return ScanContextLocalizer(config)


def make_vlad(config: VladConfig):
    from locbench_retrieval.vlad import VladLocalizer

    return VladLocalizer(config)


@hookimpl
def locbench_register_localizers(registry) -> None:
    registry.add_localizer(
        "scancontext", make_scancontext, ScanContextConfig,
        description="Scan Context place recognition (training-free; 20x60 polar height grid, "
                    "ring-key KD-tree, column shift gives yaw): pose of the best map frame turned "
                    "by the yaw offset",
        test_config={})
    registry.add_localizer(
        "vlad", make_vlad, VladConfig,
        description="PointNetVLAD place recognition (PointNet + NetVLAD 64 clusters -> 256-d, "
                    "lazy quadruplet loss, trained in fit()): pose of the best map frame",
        test_config=VLAD_TEST_CONFIG)
