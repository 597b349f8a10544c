"""Retrieval localizers for locbench: Scan Context, PointNetVLAD and the descriptor database.

Import cost: this package and `plugin.py` import numpy only; torch is imported by `vlad.py`.
"""
