# Single-shot scan-to-map ICP (locbench_icp). Mirrors locbench_icp.config.IcpConfig defaults.
# map_voxel_m / scan_voxel_m / max_range_m: null = chosen from the dataset environment at fit time
# (outdoor 0.25 / 0.75 / 80 m, indoor 0.05 / 0.1 / 15 m). Stage lengths are multiples of scan_voxel_m.
registration: VGICP
map_voxel_m: null
scan_voxel_m: null
max_range_m: null
map_frame_stride: 1
stages:
- {voxel_scale: 4.0, max_correspondence_scale: 8.0, max_iterations: 15}
- {voxel_scale: 2.0, max_correspondence_scale: 2.0, max_iterations: 20}
covariance_neighbors: 10
score_points: 2000
inlier_scale: 1.0
min_fitness: 0.5
accept_fitness: 0.9
reject_below_fitness: null
min_scan_points: 50
retrieval_method: scancontext
retrieval_config: {}
num_candidates: 5
num_threads: 1
