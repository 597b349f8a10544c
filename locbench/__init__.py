"""locbench: compare classical and learned LiDAR localizers on the same data, under the same clock."""

from locbench.hookspecs import hookimpl

__version__ = "0.1.0"

__all__ = ["__version__", "hookimpl"]
