# scr ablation: no reliability output (loss on coordinates only) and RANSAC weighing every
# correspondence alike; otherwise the `scr` defaults.
grid_cells: 128
cell_m: auto
height_slices: 8
height_range_m: auto
widths: [32, 64, 128, 192]
head_width: 96
reliability: false
epochs: 30
batch_size: 16
learning_rate: 0.001
weight_decay: 0.0001
max_train_seconds: 480.0
points_per_scan: 20000
yaw_augmentation_deg: auto
shift_augmentation_m: auto
keep_points_min: 0.5
max_validation_scans: 96
checkpoint_every: 1
ransac_hypotheses: 256
inlier_threshold_m: auto
refinement_steps: 2
min_correspondences: 6
environment: auto
seed: 0
device: auto
threads: null
progress: true
