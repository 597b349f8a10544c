"""Dataset loaders (kitti, oxford, vreloc, nclt, folder), simulated worlds, splits, preprocessing.

Importing this package is cheap (numpy only); loaders import what they need when called.
"""

from locbench.registry import DatasetOptions

__all__ = ["DatasetOptions"]
