# Deskewing on a motion-distorted town: each 0.1 s sweep is cast from the moving sensor
# (rolling_shutter), every 10 Hz frame kept; the same methods with and without deskewing.
#   locbench run --config configs/experiments/deskew.yaml
# benchmarks/deskew.py measures the same comparison and prints JSON (figures in docs/datasets.md).
dataset: synthetic-town
size: quick
dataset_options: {rolling_shutter: true, keep_every: 1, min_spacing_m: 0.0, traversals: 3, route_length_m: 150.0}
methods:
  - icp
  - icp-tracking
  - {name: icp-tracking-no-deskew, localizer: icp-tracking, config: {deskew: false}}
  - kiss
  - {name: kiss-no-deskew, localizer: kiss, config: {deskew: false}}
