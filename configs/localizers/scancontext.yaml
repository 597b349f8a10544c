# Scan Context (Kim & Kim, IROS 2018), locbench_retrieval: training-free. Mirrors
# locbench_retrieval.config.ScanContextConfig defaults. The pose answer is the best map frame's
# pose turned by the column-shift yaw; candidates() gives ranked pose hypotheses (for ICP).
num_rings: 20            # radial bins over 0 .. max_range_m
num_sectors: 60          # azimuth bins: 6 deg yaw resolution before refinement
max_range_m: null        # metres; null: 80 m (published) outdoors, indoors the 99th percentile
                         # of the map scans' horizontal point range
sensor_height_m: 2.0     # added to z so ground cells are > 0 (empty cells are 0)
ring_key_candidates: 10  # least ring-key KD-tree neighbours re-ranked by Scan Context distance
                         # (published: 10; grows to max(25, 1 % of the map) for recall@N)
yaw_refinement: true     # parabolic sub-sector yaw
pose_from: top1          # or weighted_topk (1 / distance weights over combine_k candidates)
combine_k: 3
min_points_in_range: 10  # fewer points inside the grid: LocalizerError
search_backend: auto     # auto: cKDTree for the 20-d ring keys from 2k entries, brute below
