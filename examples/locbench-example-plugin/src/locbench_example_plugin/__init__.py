"""Example locbench plugin: `example-nn`, nearest map frame by range-histogram descriptor."""

from locbench_example_plugin.localizer import ExampleNNConfig, ExampleNNLocalizer

__version__ = "0.1.0"
__all__ = ["ExampleNNConfig", "ExampleNNLocalizer", "__version__"]
