"""Simulated LiDAR worlds (synthetic-town, synthetic-room). open3d is imported only in here."""
