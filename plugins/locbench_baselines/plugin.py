"""Registers the sanity baselines."""

from __future__ import annotations

from locbench import hookimpl


@hookimpl
def locbench_register_localizers(registry) -> None:
    from locbench_baselines.mean_pose import MeanPoseConfig, MeanPoseLocalizer

    registry.add_localizer("mean-pose", MeanPoseLocalizer, MeanPoseConfig,
                           description="always answers the mean map pose (the floor of every table)")
