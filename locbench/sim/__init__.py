"""Simulated LiDAR worlds (synthetic-town, synthetic-room), registered by `locbench.sim.plugin`.
They are written in the folder layout of locbench.datasets and read back with its folder loader
(sim imports datasets, never the reverse). open3d is imported only in here."""
