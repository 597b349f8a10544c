"""Dataset loaders (kitti, oxford, vreloc, nclt, folder), splits, preprocessing. The simulated
worlds live in locbench.sim, which builds on this package (never the reverse).

Importing this package is cheap (numpy only); loaders import what they need when called.
A dataset factory's options are `locbench.registry.DatasetOptions`.
"""
