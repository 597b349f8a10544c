"""The plugin module named by the `locbench` entry point: it registers `example-nn`.

Keep this import cheap: the plugin manager imports every plugin for `locbench plugins`.
"""

from __future__ import annotations

from locbench import hookimpl
from locbench_example_plugin.localizer import ExampleNNConfig, ExampleNNLocalizer


@hookimpl
def locbench_register_localizers(registry) -> None:
    registry.add_localizer(
        "example-nn", ExampleNNLocalizer, ExampleNNConfig,
        description="nearest map frame by range-histogram descriptor (example plugin)")
