"""Registers `icp` (single-shot) and `icp-tracking` (sequential). Imports no native library."""

from __future__ import annotations

from locbench import hookimpl
from locbench.registry import Dependency
from locbench_icp.config import IcpConfig, IcpTrackingConfig


def _guess_provider(config: IcpConfig) -> dict[str, Dependency]:
    """icp is built from its retrieval method (Scan Context by default): the registry builds it."""
    return {"guess_provider": Dependency(config.retrieval_method, dict(config.retrieval_config))}


def _make_icp(config: IcpConfig, guess_provider):
    from locbench_icp.localizer import IcpLocalizer
    return IcpLocalizer(config, guess_provider=guess_provider)


def _make_icp_tracking(config: IcpTrackingConfig, guess_provider):
    from locbench_icp.localizer import IcpTrackingLocalizer
    return IcpTrackingLocalizer(config, guess_provider=guess_provider)


@hookimpl
def locbench_register_localizers(registry) -> None:
    registry.add_localizer(
        "icp", _make_icp, IcpConfig, sequential=False, dependencies=_guess_provider,
        description="Scan-to-map ICP (small_gicp VGICP) on a voxelised map, seeded by Scan Context "
                    "candidates; single-shot")
    registry.add_localizer(
        "icp-tracking", _make_icp_tracking, IcpTrackingConfig, sequential=True,
        dependencies=_guess_provider,
        description="Scan-to-map ICP tracking: previous pose + constant velocity, global "
                    "re-initialisation by retrieval when fitness drops")
