# A seconds-sized PointLoc for tests and smoke runs (pointloc.config.tiny_config()).
architecture: pointloc
num_points: 256
sa_centres: [64, 32, 16]
sa_radii: [0.4, 0.8, 1.6]
radius_scale: 1.0
sa_samples: [8, 8, 8]
sa_mlps:
- [16, 16, 32]
- [32, 32]
- [32, 32]
normalize_group_xyz: true
attention: true
ga_mlp: [32, 64]
feature_dim: 64
regressor: four-fc
regressor_hidden: [64, 32, 16]
leaky_relu_slope: 0.2
dcp_embedding_dim: 32
dgcnn_k: 8
standardize_translation: true
resample_each_epoch: true
jitter_m: 0.0
yaw_augmentation_deg: 0.0
max_train_scans: null
pool_factor: 2.0
geometry_backend: torch
epochs: 2
batch_size: 4
learning_rate: 0.0002
adam_betas: [0.9, 0.999]
weight_decay: 0.0
lr_schedule: constant
beta0: 0.0
gamma0: 0.0
learn_loss_weights: true
grad_clip_norm: null
max_train_seconds: null
validate_every: 1
checkpoint_every: 1
selection_statistic: auto
environment: unknown
seed: 0
device: auto
precision: fp32
threads: null
progress: false
