"""Registers the PointLoc family with locbench. Cheap to import: torch loads in the factory."""

from __future__ import annotations

from locbench import hookimpl


def make_localizer(config):
    """Factory for every method of the family (the config's fields pick the variant)."""
    from locbench_pointloc.localizer import PointLocLocalizer  # noqa: PLC0415 - imports torch

    return PointLocLocalizer(config)


def test_config(name: str) -> dict:
    """The smallest config of a method for the contract suite: pointloc's tiny network, 1 epoch."""
    from pointloc.config import tiny_config  # noqa: PLC0415 - pydantic only, no torch

    values = tiny_config(epochs=1, threads=1).model_dump(mode="json")
    if name == "dcp-pointnet":
        values["architecture"] = "dcp-pointnet"
    elif name == "dcp-dgcnn":
        values["architecture"] = "dcp-dgcnn"
    elif name == "pointloc-no-attention":
        values["attention"] = False
    elif name == "pointloc-two-fc":
        values["regressor"] = "two-fc"
    elif name == "pointloc-4096":
        values["num_points"] = 128
    return values


@hookimpl
def locbench_register_localizers(registry) -> None:
    from locbench_pointloc.configs import METHODS  # noqa: PLC0415

    for name, (config_model, description) in METHODS.items():
        registry.add_localizer(name, make_localizer, config_model, description=description,
                               sequential=False, code_packages=("pointloc",),
                               test_config=test_config(name))
