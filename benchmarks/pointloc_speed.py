"""PointLoc speed on this machine: per-scan inference latency (geometry + network) for the paper
and default configs in fp32 and bf16, and training time per scan; prints JSON.

Times are medians over repeats; ratios are to the default config's fp32 inference timed in the
same run (`baseline`), so runs on different or busy machines compare.

    .venv/bin/python benchmarks/pointloc_speed.py [--threads 2] [--repeats 5] [--skip-paper]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import torch

from pointloc.config import PointLocConfig, paper_config
from pointloc.data import inference_sample
from pointloc.inference import autocast
from pointloc.losses import PoseLoss
from pointloc.model import build_model, parameter_count


def scan(points: int = 60_000, seed: int = 0) -> np.ndarray:
    """A LiDAR-like scan: rings on a ground plane plus walls, ~1-60 m (float32 [points, 3])."""
    rng = np.random.default_rng(seed)
    az = rng.uniform(-np.pi, np.pi, points)
    rng_m = np.exp(rng.uniform(np.log(1.0), np.log(60.0), points))
    z = rng.normal(-1.5, 0.3, points) + (rng_m > 20) * rng.uniform(0, 6, points)
    return np.column_stack([rng_m * np.cos(az), rng_m * np.sin(az), z]).astype(np.float32)


def timed(fn, repeats: int) -> float:
    fn()  # warm-up
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def inference_ms(config: PointLocConfig, precision: str, repeats: int) -> dict[str, float]:
    torch.manual_seed(0)
    model = build_model(config).eval()
    raw = scan()
    xyz = torch.from_numpy(inference_sample(raw, config.num_points)[None])

    def geometry():
        return model.geometry(xyz)

    geo = geometry()

    def network():
        with torch.inference_mode(), autocast(torch.device("cpu"), precision):
            model(xyz, geo)

    def whole():
        x = torch.from_numpy(inference_sample(raw, config.num_points)[None])
        with torch.inference_mode():
            g = model.geometry(x)
            with autocast(torch.device("cpu"), precision):
                model(x, g)

    return {"geometry_ms": 1e3 * timed(geometry, repeats), "network_ms": 1e3 * timed(network, repeats),
            "total_ms": 1e3 * timed(whole, repeats)}


def train_ms_per_scan(config: PointLocConfig, precision: str, batch: int, repeats: int) -> dict[str, float]:
    torch.manual_seed(0)
    model = build_model(config).train()
    loss_fn = PoseLoss()
    opt = torch.optim.Adam(list(model.parameters()) + list(loss_fn.parameters()), lr=1e-3)
    xyz = torch.from_numpy(np.stack([inference_sample(scan(seed=i), config.num_points) for i in range(batch)]))
    target = torch.randn(batch, 3)
    geo = model.geometry(xyz)

    def step():
        with autocast(torch.device("cpu"), precision):
            t, q = model(xyz, geo)
        loss, _ = loss_fn(t, q, target, target * 0.1)
        opt.zero_grad()
        loss.backward()
        opt.step()

    geometry = timed(lambda: model.geometry(xyz), repeats)
    return {"step_ms_per_scan": 1e3 * timed(step, repeats) / batch,
            "geometry_ms_per_scan": 1e3 * geometry / batch}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--skip-paper", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    configs = {"default": PointLocConfig(radius_scale=4.0), "4096": PointLocConfig(radius_scale=4.0, num_points=4096)}
    if not args.skip_paper:
        configs["paper"] = paper_config()
    out: dict = {"threads": args.threads, "torch": str(torch.__version__), "inference": {}, "training": {}}
    for name, cfg in configs.items():
        out["inference"][name] = {"parameters": parameter_count(build_model(cfg)),
                                  "num_points": cfg.num_points}
        for precision in ("fp32", "bf16"):
            out["inference"][name][precision] = inference_ms(cfg, precision, args.repeats)
    for precision in ("fp32", "bf16"):
        out["training"][f"train_default_{precision}"] = train_ms_per_scan(
            configs["default"], precision, args.batch, max(2, args.repeats // 2))
    baseline = out["inference"]["default"]["fp32"]["total_ms"]
    out["baseline"] = "default fp32 inference total_ms"
    out["ratios"] = {f"{name}_{p}": out["inference"][name][p]["total_ms"] / baseline
                     for name in configs for p in ("fp32", "bf16")}
    out["ratios"].update({k: v["step_ms_per_scan"] / baseline for k, v in out["training"].items()})
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
