"""Registers `scr` and its ablation `scr-uniform` with locbench. Cheap to import: torch loads in
the factory."""

from __future__ import annotations

from locbench import hookimpl


def make_localizer(config):
    from locbench_scr.localizer import ScrLocalizer  # noqa: PLC0415 - imports torch

    return ScrLocalizer(config)


def test_config(name: str) -> dict:
    """A seconds-sized scr for the contract suite: a 32-cell grid, narrow network, 2 epochs."""
    return {"grid_cells": 32, "cell_m": 1.5, "widths": [8, 16, 16, 16], "head_width": 16,
            "epochs": 2, "batch_size": 8, "points_per_scan": 512, "ransac_hypotheses": 64,
            "max_train_seconds": None, "reliability": name == "scr", "threads": 1}


@hookimpl
def locbench_register_localizers(registry) -> None:
    from locbench_scr.config import METHODS  # noqa: PLC0415 - pydantic only

    for name, (config_model, description) in METHODS.items():
        registry.add_localizer(name, make_localizer, config_model, description=description,
                               sequential=False, code_packages=("pointloc",),
                               test_config=test_config(name))
