"""Registers `icp` (single-shot) and `icp-tracking` (sequential). Imports no native library."""

from __future__ import annotations

from locbench import hookimpl
from locbench_icp.config import IcpConfig, IcpTrackingConfig


def _make_icp(config: IcpConfig):
    from locbench_icp.localizer import IcpLocalizer
    return IcpLocalizer(config)


def _make_icp_tracking(config: IcpTrackingConfig):
    from locbench_icp.localizer import IcpTrackingLocalizer
    return IcpTrackingLocalizer(config)


@hookimpl
def locbench_register_localizers(registry) -> None:
    registry.add_localizer(
        "icp", _make_icp, IcpConfig, sequential=False,
        description="Scan-to-map ICP (small_gicp VGICP) on a voxelised map, seeded by Scan Context "
                    "candidates; single-shot")
    registry.add_localizer(
        "icp-tracking", _make_icp_tracking, IcpTrackingConfig, sequential=True,
        description="Scan-to-map ICP tracking: previous pose + constant velocity, global "
                    "re-initialisation by retrieval when fitness drops")
