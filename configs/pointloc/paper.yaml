# PointLoc as the paper specifies it (pointloc.config.paper_config()): N = 20,480 points,
# SA 2048/1024/512/256 centres, radii 0.2/0.4/0.8/1.2 m, 64/32/16/16 samples, self-attention,
# group-all 256-512-1024 + FC 1024, two FC 1024-512-128-64-3 branches (LeakyReLU 0.2),
# Adam lr 1e-3 (constant), betas 0.9/0.999, beta0 0, gamma0 -3, batch 32, 100 epochs, fp32.
# 3.29 M parameters. Use: python -m pointloc.train --config configs/pointloc/paper.yaml ...
architecture: pointloc
num_points: 20480
sa_centres: [2048, 1024, 512, 256]
sa_radii: [0.2, 0.4, 0.8, 1.2]
radius_scale: 1.0
sa_samples: [64, 32, 16, 16]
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
yaw_augmentation_deg: 0.0
max_train_scans: null
pool_factor: 2.0
geometry_backend: auto
epochs: 100
batch_size: 32
learning_rate: 0.001
adam_betas: [0.9, 0.999]
weight_decay: 0.0
lr_schedule: constant
beta0: 0.0
gamma0: -3.0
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
progress: true
