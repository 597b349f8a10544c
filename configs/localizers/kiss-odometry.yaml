# KISS-ICP odometry only, anchored by one initial fix (locbench_kiss). Mirrors KissOdometryConfig.
max_range_m: null
min_range_m: null
voxel_size_m: null
max_num_threads: 1
fixes: false
fix_every_frames: 10
fix_when_position_std_m: 0.5
global_method: icp
global_config: {}
fix_min_fitness: 0.5
odometry_sigma_translation_m: 0.05
odometry_sigma_fraction: 0.05
odometry_sigma_rotation_deg: 0.2
fix_sigma_translation_m: 0.2
fix_sigma_rotation_deg: 0.3
fix_gate_m: 2.0
fix_gate_deg: 5.0
fix_consistency_m: 1.0
fix_consistency_deg: 3.0
bootstrap_fixes: 2
huber_k: 1.345
deskew: true  # with per-point times: KISS-ICP's deskewing
deskew_baseline_frames: 5
