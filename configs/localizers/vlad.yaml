# PointNetVLAD (Uy & Lee, CVPR 2018), locbench_retrieval: trained in fit() (the runner caches it).
# Mirrors locbench_retrieval.config.VladConfig defaults.
# Architecture as published: PointNet (3x3 input T-Net) -> 1024-d point features -> NetVLAD with
# 64 clusters -> FC 256 -> context gating -> L2 norm (17.9 M parameters, 72 MB float32).
# Training budget (2 shared CPU cores): at most 300 s or 2000 Adam steps, whichever comes first;
# each step is 6 places x 2 scans (in-batch lazy quadruplets) with 1024 of each scan's 4096 points.
# Measured on synthetic-town default (1172 map frames, 1 torch thread, machine shared): 88 steps in
# 300 s, then embedding the map at ~0.2-0.3 s per scan (~6 min); fit 11.5 min in all; validation
# recall@1 (25 m) 99 %, query recall@1 99.8 %. On a GPU raise max_train_seconds / max_steps.
num_points: 4096             # points per scan at query and map time (the paper's baseline: 8192)
max_range_m: null            # m; null: 80 m outdoors, indoors the 99th percentile of map ranges
feature_dim: 1024
num_clusters: 64
output_dim: 256
input_transform: true
feature_transform: false     # the 64x64 T-Net doubles the backbone cost; off by default
context_gating: true
positive_radius_m: null      # null: dataset metadata positive_radius_m, else 10 m outdoors
negative_radius_m: null      # null: dataset metadata negative_radius_m, else 25 m outdoors
margin_negative: 0.5         # lazy quadruplet alpha
margin_other_negative: 0.2   # lazy quadruplet beta
places_per_batch: 6
views_per_place: 2
learning_rate: 0.001
weight_decay: 0.0
max_steps: 2000
max_train_seconds: 300.0
train_points: 1024
augment_yaw_deg: 0.0         # the simulated traversals drive the loop in one direction
mixed_precision: auto        # bf16 on CUDA; fp32 on CPU (bf16 was slower here)
device: auto                 # CUDA when present
threads: null
embed_batch_size: 16
pose_from: top1
combine_k: 3
search_backend: auto         # brute force at 256-d (measured faster than KD-trees at 1k-100k)
seed: null                   # null: the runner's seed
