"""PointLoc: deep 6-DoF pose regression from one LiDAR scan (Wang et al., PointLoc, 2021).

A standalone PyTorch package (it never imports locbench):

- `pointloc.ops`: farthest point sampling, ball query and grouping as pure functions on
  `[B, N, C]` tensors (one code path for CPU and CUDA; open3d's CPU kernels as a fast path).
- `pointloc.model`: the PointLoc network (4 set-abstraction layers, self-attention mask, group-all
  layers, two 4-FC regressor branches) and the DCP-style PointNet / DGCNN baselines.
- `pointloc.losses`: the learnable-weight L1 loss on t and log q (beta0 = 0, gamma0 = -3).
- `pointloc.data`: scan sampling, pose targets (standardised t, log q on w >= 0) and inverse maps.
- `pointloc.train`: training loop (Adam, validation-based model selection, resume, CSV metrics,
  DistributedDataParallel under torchrun: `python -m pointloc.train --help`).
- `pointloc.checkpoint`: atomic checkpoint writing, `weights_only=True` loading.
"""

__version__ = "0.1.0"
