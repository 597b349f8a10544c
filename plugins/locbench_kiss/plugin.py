"""Registers `kiss` (KISS-ICP + GTSAM fixes) and `kiss-odometry`. Imports no native library."""

from __future__ import annotations

from locbench import hookimpl
from locbench.registry import Dependency
from locbench_kiss.config import KissConfig, KissOdometryConfig


def _global_localizer(config: KissConfig) -> dict[str, Dependency]:
    """kiss is built from its global (fix) localizer (`icp` by default): the registry builds it."""
    return {"global_localizer": Dependency(config.global_method, dict(config.global_config))}


def _make_kiss(config: KissConfig, global_localizer):
    from locbench_kiss.localizer import KissLocalizer
    return KissLocalizer(config, global_localizer=global_localizer)


@hookimpl
def locbench_register_localizers(registry) -> None:
    registry.add_localizer(
        "kiss", _make_kiss, KissConfig, sequential=True, dependencies=_global_localizer,
        description="KISS-ICP odometry smoothed by an iSAM2 pose graph with robust absolute fixes "
                    "from `icp` every k frames or when the marginal covariance grows")
    registry.add_localizer(
        "kiss-odometry", _make_kiss, KissOdometryConfig, sequential=True, dependencies=_global_localizer,
        description="KISS-ICP odometry alone, anchored in the map by one initial `icp` fix")
