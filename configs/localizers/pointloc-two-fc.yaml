# PointLoc ablation: two FC layers (1024-512-6) regress the pose jointly (paper 'Pose Regressor').
architecture: pointloc
num_points: 8192
sa_centres: [128, 64, 32, 16]
sa_radii: auto
radius_scale: 1.0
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
regressor: two-fc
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
epochs: 24
batch_size: 16
learning_rate: 0.0002
adam_betas: [0.9, 0.999]
weight_decay: 0.0
lr_schedule: cosine
beta0: 0.0
gamma0: 0.0
learn_loss_weights: true
grad_clip_norm: null
max_train_seconds: 1200.0
validate_every: 1
checkpoint_every: 1
selection_statistic: auto
environment: unknown
seed: 0
device: auto
precision: bf16
threads: null
progress: true
