"""The plugin module named by the `locbench` entry point: it registers `example-nn` and a dataset.

Keep this import cheap: the plugin manager imports every plugin, even for `locbench plugins`.
"""

from __future__ import annotations

from locbench import hookimpl
from locbench_example_plugin.localizer import ExampleNNConfig, ExampleNNLocalizer


@hookimpl
def locbench_register_localizers(registry) -> None:
    registry.add_localizer(
        "example-nn", ExampleNNLocalizer, ExampleNNConfig,
        description="nearest map frame by range-histogram descriptor (example plugin)")


def make_example_tiny(options):
    """The contract kit's tiny world (a few dozen scans of boxes, numpy only) as a dataset."""
    from locbench.testing import tiny_dataset

    return tiny_dataset(options.seed)


@hookimpl
def locbench_register_datasets(registry) -> None:
    registry.add_dataset(
        "example-tiny", make_example_tiny,
        description="44 scans of boxes and walls on a loop (locbench.testing.tiny_dataset; example plugin)")
