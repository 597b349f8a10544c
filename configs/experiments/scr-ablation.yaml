# scr against PointLoc and the floor, with the reliability-weighting ablation (`scr-uniform`:
# no reliability output, uniform RANSAC weights), same seed, same data.
#   locbench run --config configs/experiments/scr-ablation.yaml [--quick]
dataset: synthetic-town
methods: [scr, scr-uniform, pointloc, mean-pose]
seed: 0
