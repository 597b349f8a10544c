"""Write the YAML mirrors of the config defaults (configs/localizers/*.yaml, configs/pointloc/).

    python plugins/locbench_pointloc/yaml_configs.py [REPO_ROOT]

The locbench method configs are generated from the adapter's models, so file and code cannot
drift (tests/pointloc/test_plugin.py checks they agree). The comments live in HEADERS.
"""

from __future__ import annotations

import sys
from pathlib import Path

import yaml

HEADERS: dict[str, str] = {
    "pointloc": """\
# PointLoc, CPU-sized default (method `pointloc`). Mirrors pointloc.config.PointLocConfig defaults.
# Chosen so that `locbench run --methods pointloc,...` on synthetic-town (default size, 1,172 map
# scans) trains on 2 CPU cores in about 12 minutes; the network is the paper's:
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
""",
    "pointloc-no-attention": "# PointLoc ablation: without the self-attention mask (paper 'w/o SA').\n",
    "pointloc-4096": "# PointLoc ablation: 4,096 input points, same network (paper '4096 Points').\n",
    "pointloc-two-fc": ("# PointLoc ablation: two FC layers (1024-512-6) regress the pose jointly "
                        "(paper 'Pose Regressor').\n"),
    "pointloc-paper": ("# PointLoc with the paper's numbers (same as configs/pointloc/paper.yaml). "
                       "GPU-sized:\n# about 1 s per scan forward on 2 CPU cores; hours per epoch.\n"),
    "dcp-pointnet": ("# DCP baseline: DCP's PointNet embedding (3-64-64-64-128-512, max-pooled) "
                     "feeding PointLoc's\n# FC 1024 and two-branch regressor; same data, loss and "
                     "training as `pointloc`.\n"),
    "dcp-dgcnn": ("# DCP baseline: DCP's DGCNN embedding (4 EdgeConv layers, k = 20, dynamic graph) "
                  "feeding PointLoc's\n# regressor. 1,024 points (DCP's own size): the kNN graph is "
                  "O(N^2) per layer.\n"),
}
PAPER_HEADER = """\
# PointLoc as the paper specifies it (pointloc.config.paper_config()): N = 20,480 points,
# SA 2048/1024/512/256 centres, radii 0.2/0.4/0.8/1.2 m, 64/32/16/16 samples, self-attention,
# group-all 256-512-1024 + FC 1024, two FC 1024-512-128-64-3 branches (LeakyReLU 0.2),
# Adam lr 1e-3 (constant), betas 0.9/0.999, beta0 0, gamma0 -3, batch 32, 100 epochs, fp32.
# 3.29 M parameters. Use: python -m pointloc.train --config configs/pointloc/paper.yaml ...
"""
TINY_HEADER = "# A seconds-sized PointLoc for tests and smoke runs (pointloc.config.tiny_config()).\n"


def render(header: str, values: dict) -> str:
    return header + yaml.safe_dump(values, sort_keys=False, default_flow_style=None)


def main(root: str = ".") -> None:
    from pointloc.config import paper_config, tiny_config  # noqa: PLC0415

    root_path = Path(root)
    sys.path.insert(0, str(root_path / "plugins"))
    from locbench_pointloc.configs import METHODS  # noqa: PLC0415

    for name, (model, _) in METHODS.items():
        path = root_path / "configs" / "localizers" / f"{name}.yaml"
        path.write_text(render(HEADERS[name], model().model_dump(mode="json")))
    (root_path / "configs" / "pointloc").mkdir(parents=True, exist_ok=True)
    (root_path / "configs" / "pointloc" / "paper.yaml").write_text(
        render(PAPER_HEADER, paper_config().model_dump(mode="json")))
    (root_path / "configs" / "pointloc" / "tiny.yaml").write_text(
        render(TINY_HEADER, tiny_config().model_dump(mode="json")))


if __name__ == "__main__":
    main(*sys.argv[1:])
