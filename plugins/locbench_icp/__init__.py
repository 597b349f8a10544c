"""locbench_icp: scan-to-map ICP localizers (`icp` single-shot, `icp-tracking` sequential).

Heavy libraries (small_gicp) are imported only in `registration.py`.
"""
