"""Registers the PointLoc family with locbench. Cheap to import: torch loads in the factory."""

from __future__ import annotations

from locbench import hookimpl


def make_localizer(config):
    """Factory for every method of the family (the config's fields pick the variant)."""
    from locbench_pointloc.localizer import PointLocLocalizer  # noqa: PLC0415 - imports torch

    return PointLocLocalizer(config)


@hookimpl
def locbench_register_localizers(registry) -> None:
    from locbench_pointloc.configs import METHODS  # noqa: PLC0415

    for name, (config_model, description) in METHODS.items():
        registry.add_localizer(name, make_localizer, config_model, description=description,
                               sequential=False)
