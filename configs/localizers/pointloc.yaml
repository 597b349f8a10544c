# PointLoc, CPU-sized default (method `pointloc`). Mirrors pointloc.config.PointLocConfig defaults.
# Chosen so that `locbench run --methods pointloc,...` on synthetic-town (default size, 1,172 map
# scans) trains on 2 CPU cores in about 11 minutes; the network is the paper's:
# - Same layers and widths as the paper (SA MLPs, self-attention, group-all 256-512-1024, FC 1024,
#   two 1024-512-128-64-3 branches): 3.29 M parameters, 13.2 MB model.pt.
# - SA centres 128/64/32/16 (paper 2048/1024/512/256) with 32/16/16/16 samples (paper
#   64/32/16/16): the SA MLPs run on centres x samples rows, ~25x fewer FLOPs per scan.
# - num_points 8192 (paper 20,480): sets the point density inside the balls; the geometry (FPS,
#   ball query, open3d kernels) costs a few ms per scan and the network cost does not depend on it.
# - sa_radii 'auto': measured on the training scans so that a typical ball holds its K distinct
#   points (synthetic-town: 7.5/23/37/67 m); stored in the checkpoint. With radii scaled from the
#   paper's, SA2-4 balls held only their own centre and the model stayed at the mean pose
#   (town, 8 epochs: val mean 53 m with them, 10.6 m with 'auto').
# - Rotations are regressed relative to a fitted reference heading (pointloc.data), which moves
#   log q's jump at +-180 deg off the street grid's headings (town rotation error at 8 epochs:
#   21 deg without, 12 deg with).
# - gamma0 = 0 (paper -3). With standardised t the paper's init weights rotation 20x over
#   translation; beta/gamma move ~lr per step, so in a few hundred steps translation barely
#   trained. configs/pointloc/paper.yaml keeps -3.
# - lr 2e-4 with cosine decay (town, 8 epochs: 1e-3 reached 53 m, 2e-4 27 m; 5e-5 slower); batch
#   16; 24 epochs; bf16 autocast (AMX) for the encoder.
# - yaw_augmentation_deg 'auto': scans turned by a random yaw (label turned with them) indoors.
# - max_train_seconds 1200 caps training on a slow or busy machine; the selected model is the best
#   validated epoch so far. Model selection on the validation split only.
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
