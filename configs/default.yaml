# The main job: `locbench run --methods pointloc,vlad,icp` on the built-in simulated town.
# Every key is a field of locbench.runner.RunConfig; unknown keys are rejected.
# Method configs come from each localizer's defaults (configs/localizers/<name>.yaml mirrors them);
# override per method with {name: ..., localizer: ..., config: {...}} entries.
dataset: synthetic-town        # NAME, or KIND:PATH for a loader (kitti:/data/kitti, folder:/my/scans)
size: default                  # quick | default (simulated worlds only)
methods: [pointloc, vlad, icp]
seed: 0
threads: null                  # null: all cores
device: auto                   # auto (CUDA when present) | cpu | cuda
warmup_frames: 2               # untimed localize() calls before each method's timed pass
frame_timeout_s: 120.0         # a frame that takes longer is recorded as failed
align: none                    # none | se3 (Umeyama; only for odometry-only comparisons)
