# PointLoc ablations side by side (the paper's Table: full, w/o self-attention, 4,096 points,
# two-FC pose regressor), all on the CPU-sized default otherwise. Each variant is also a
# registered method (pointloc-no-attention, pointloc-4096, pointloc-two-fc); the mapping form
# below is the explicit equivalent.
#   locbench run --config configs/experiments/pointloc-ablation.yaml
dataset: synthetic-town
methods:
  - pointloc
  - {name: pointloc-no-attention, localizer: pointloc, config: {attention: false}}
  - {name: pointloc-4096, localizer: pointloc, config: {num_points: 4096}}
  - {name: pointloc-two-fc, localizer: pointloc, config: {regressor: two-fc}}
