# PointLoc, CPU-sized default (method `pointloc`). Mirrors pointloc.config.PointLocConfig defaults.
# Chosen so that `locbench run --methods pointloc,...` on synthetic-town (default size) trains on
# 2 CPU cores inside the main job's ~10-15 min budget, with the paper's network otherwise intact:
# - Same layers and widths as the paper (SA MLPs, self-attention, group-all 256-512-1024, FC 1024,
#   two 1024-512-128-64-3 branches): 3.29 M parameters, ~13 MB float32.
# - SA centres 256/128/64/32 (paper 2048/1024/512/256) with 32/16/16/16 samples (paper
#   64/32/16/16): the SA MLPs run on centres x samples rows, so this is ~10x fewer FLOPs per scan.
# - num_points 8192 (paper 20,480): density inside the balls; geometry (FPS, ball query) costs only
#   a few ms per scan with open3d's kernels and the network cost does not depend on it.
# - Radii 0.4/0.8/1.6/3.2 m times radius_scale; 'auto' sets radius_scale = median point range of
#   the training scans / 2 m (room ~0.7, town ~4), so one default serves rooms and streets.
#   The resolved number is stored in the checkpoint.
# - bf16 autocast (AMX on this CPU): ~1.5-2x faster network than fp32, same accuracy here.
# - Cosine learning-rate decay over the epochs (paper: constant 1e-3) converges in few epochs;
#   batch 16; model selection on the validation split (mean error relative to the mean pose).
# - max_train_seconds caps training (the selected model is the best validated epoch so far).
architecture: pointloc
num_points: 8192
sa_centres: [256, 128, 64, 32]
sa_radii: [0.4, 0.8, 1.6, 3.2]
radius_scale: auto
radius_reference_range_m: 2.0
sa_samples: [32, 16, 16, 16]
sa_mlps:
- [64, 64, 128]
- [128, 128, 256]
- [128, 128, 256]
- [128, 128, 256]
normalize_group_xyz: true
attention: true
ga_mlp: [256, 512, 1024]
feature_dim: 1024
regressor: four-fc
regressor_hidden: [512, 128, 64]
leaky_relu_slope: 0.2
dcp_embedding_dim: 512
dgcnn_k: 20
standardize_translation: true
resample_each_epoch: true
jitter_m: 0.0
yaw_augmentation_deg: auto
max_train_scans: null
pool_factor: 2.0
geometry_backend: auto
epochs: 12
batch_size: 16
learning_rate: 0.001
adam_betas: [0.9, 0.999]
weight_decay: 0.0
lr_schedule: cosine
beta0: 0.0
gamma0: -3.0
learn_loss_weights: true
grad_clip_norm: null
max_train_seconds: 840.0
validate_every: 1
checkpoint_every: 1
selection_statistic: auto
environment: unknown
seed: 0
device: auto
precision: bf16
threads: null
progress: true
