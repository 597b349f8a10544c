"""scr inference speed on this machine against PointLoc's CPU default, timed in the same run;
prints JSON.

One scan (batch 1), the default configs resolved for outdoor (the town):
- scr: BEV projection (numpy), network forward (float32, BatchNorm in eval mode), weighted
  RANSAC + Kabsch refit (numpy), and the whole `ScrPredictor.predict` call;
- pointloc: `PointLocPredictor.predict` with the CPU default config (what `locbench run` uses).
Both models have non-identity BatchNorm statistics (a few training-mode passes) and random
weights: the time of neither depends on the weights (scr's RANSAC draws a fixed number of
hypotheses). The scan is the LiDAR-like cloud of benchmarks/pointloc_speed.py (60,000 points).
Times are medians (and p90) over repeats; the thread count is set and recorded.

    .venv/bin/python benchmarks/scr_speed.py [--threads 2] [--repeats 30]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "plugins"))
from pointloc_speed import TOWN_RADII, _trained_like, scan  # noqa: E402

from locbench_scr.bev import project  # noqa: E402
from locbench_scr.config import ScrConfig  # noqa: E402
from locbench_scr.ransac import ransac_pose  # noqa: E402
from locbench_scr.train import SceneNormalizer, ScrPredictor, build_network, grid_of  # noqa: E402
from pointloc.config import PointLocConfig  # noqa: E402
from pointloc.data import PoseNormalizer  # noqa: E402
from pointloc.inference import PointLocPredictor  # noqa: E402

CPU = torch.device("cpu")


def samples_ms(fn, repeats: int) -> dict:
    fn()  # warm-up
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - start))
    return {"p50": float(np.median(times)), "p90": float(np.percentile(times, 90))}


def scr_predictor(config: ScrConfig) -> ScrPredictor:
    torch.manual_seed(0)
    net = build_network(config).train()
    grid = grid_of(config)
    projections = [project(scan(seed=20 + i), grid) for i in range(2)]
    with torch.no_grad():
        for _ in range(2):
            net(torch.from_numpy(np.stack([p.features for p in projections])),
                torch.from_numpy(np.stack([p.cell_offsets for p in projections])))
    return ScrPredictor(net.eval(), config, SceneNormalizer(np.zeros(3), 150.0), CPU)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    raw = scan()
    config = ScrConfig().resolve_environment("outdoor")
    predictor = scr_predictor(config)
    proj = project(raw, predictor.grid)
    features = torch.from_numpy(proj.features[None])
    offsets = torch.from_numpy(proj.cell_offsets[None])
    source, target, weights = predictor.correspondences(raw)

    def network():
        with torch.inference_mode():
            return predictor.net(features, offsets)

    scr = {"projection_ms": samples_ms(lambda: project(raw, predictor.grid), args.repeats),
           "network_ms": samples_ms(network, args.repeats),
           "ransac_ms": samples_ms(lambda: ransac_pose(
               source, target, weights, threshold=float(config.inlier_threshold_m),
               hypotheses=config.ransac_hypotheses, refinement_steps=config.refinement_steps),
               args.repeats),
           "total_ms": samples_ms(lambda: predictor.predict(raw), args.repeats),
           "correspondences": int(len(source)),
           "parameters": int(sum(p.numel() for p in predictor.net.parameters()))}
    pl_config = PointLocConfig(sa_radii=TOWN_RADII)
    pointloc = PointLocPredictor(_trained_like(pl_config), PoseNormalizer(np.zeros(3), np.full(3, 50.0)),
                                 pl_config, CPU)
    pl = {"total_ms": samples_ms(lambda: pointloc.predict(raw), args.repeats),
          "precision": pl_config.precision}
    print(json.dumps({"benchmark": "scr_speed", "threads": args.threads, "repeats": args.repeats,
                      "scan_points": int(len(raw)), "scr": scr, "pointloc_cpu_default": pl,
                      "scr_over_pointloc_p50": scr["total_ms"]["p50"] / pl["total_ms"]["p50"],
                      "target_ms": 30.0, "meets_target": scr["total_ms"]["p50"] <= 30.0}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
