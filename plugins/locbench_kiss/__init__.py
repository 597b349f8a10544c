"""locbench_kiss: KISS-ICP odometry smoothed by a GTSAM pose graph with absolute fixes.

Native libraries are imported only in `odometry.py` (kiss_icp) and `graph.py` (gtsam).
"""
