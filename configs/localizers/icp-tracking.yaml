# Sequential ICP tracking (locbench_icp). Mirrors IcpTrackingConfig defaults.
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
tracking_stages:
- {voxel_scale: 4.0, max_correspondence_scale: 6.0, max_iterations: 10}
- {voxel_scale: 2.0, max_correspondence_scale: 2.0, max_iterations: 20}
reinit_fitness: 0.8
constant_velocity: true
max_frame_motion_scale: 20.0
deskew: true  # with per-point times: constant-velocity deskew to the scan stamp
deskew_baseline_frames: 5
