"""Write the YAML mirrors of the scr config defaults (configs/localizers/scr*.yaml).

    python plugins/locbench_scr/yaml_configs.py [REPO_ROOT]

Generated from the config models, so file and code cannot drift (tests/core/test_configs.py checks
they agree). The comments live in HEADERS.
"""

from __future__ import annotations

import sys
from pathlib import Path

HEADERS: dict[str, str] = {
    "scr": """\
# LiDAR scene-coordinate regression (method `scr`), CPU-sized default. Mirrors
# locbench_scr.config.ScrConfig. 'auto' fields resolve from the dataset's environment
# (locbench_scr.config.ENVIRONMENT_DEFAULTS): outdoor 1 m cells (+-64 m), 8 height slices over
# -2.6..5.4 m in the sensor frame, yaw augmentation +-10 deg, shift +-1 m, inlier threshold 1.5 m;
# indoor 0.08 m cells (+-5.1 m), slices over -0.8..2.4 m, yaw +-180 deg, shift +-0.3 m, 0.15 m.
# - Projection: 128 x 128 BEV cells, 8 occupancy planes + mean height + 2 coordinate planes.
# - Network: residual 2D CNN (strides 2/4/8/16, dilated context, decoder to 1/4): one world xyz
#   and one reliability logit per 4 x 4-cell output cell (32 x 32 correspondences at most).
# - Loss: coordinate distance on every occupied cell + binary cross-entropy of the reliability
#   against the cell's soft inlier score exp(-(d / inlier threshold)^2).
# - Pose: RANSAC over 256 3-point hypotheses sampled by reliability, soft weighted inlier score,
#   weighted Kabsch refit on the inliers (2 rounds).
# - Training: AdamW, one-cycle lr 1e-3 (2e-3: validation error
#   jumped more between epochs on the quick town), batch 16, 30 epochs, capped at max_train_seconds; model
#   selection on the validation split (mean translation error outdoors, median indoors).
# - Budget, measured on a shared 2-core machine (1 thread, load 1-7): quick town (152 map scans)
#   30 epochs in 6-14 min, 0.89 m / 1.35 deg; default town (1,172 scans) 70-300 s per epoch, so
#   max_train_seconds stops the 30-epoch schedule before its learning rate has decayed there
#   (`epochs: 8` took 11.6 min and reached 6.65 m / 8.66 deg). The 8-minute target is not met.
""",
    "scr-uniform": ("# scr ablation: no reliability output (loss on coordinates only) and RANSAC "
                    "weighing every\n# correspondence alike; otherwise the `scr` defaults.\n"),
}


def main(root: str = ".") -> None:
    root_path = Path(root)
    sys.path.insert(0, str(root_path / "plugins"))
    from locbench_pointloc.yaml_configs import render  # noqa: PLC0415
    from locbench_scr.config import METHODS  # noqa: PLC0415

    for name, (model, _) in METHODS.items():
        path = root_path / "configs" / "localizers" / f"{name}.yaml"
        path.write_text(render(HEADERS[name], model().model_dump(mode="json")))


if __name__ == "__main__":
    main(*sys.argv[1:])
