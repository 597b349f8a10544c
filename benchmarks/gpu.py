"""PointLoc on an accelerator: per-scan inference latency and training throughput for the paper
and default configs on CUDA (geometry by the pure-PyTorch ops on the GPU), printed as JSON.

    .venv/bin/python benchmarks/gpu.py [--device cuda] [--repeats 10] [--batch 32]

Without CUDA it reports {"cuda": false} unless --device cpu is given (which exercises the same
code path on the CPU, slowly). Ratios are to the default config's inference timed in the same run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import torch

from pointloc.config import PointLocConfig, paper_config
from pointloc.inference import autocast
from pointloc.losses import PoseLoss
from pointloc.model import build_model, parameter_count

# The default config's 'auto' radii as resolved on synthetic-town's training scans (metres);
# the speed does not depend on them, a model needs numbers to be built without data.
TOWN_RADII = [7.48, 23.33, 37.22, 66.6]


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def timed(fn, device: torch.device, repeats: int) -> float:
    fn()
    _sync(device)
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        _sync(device)
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def measure(config: PointLocConfig, device: torch.device, batch: int, repeats: int) -> dict:
    torch.manual_seed(0)
    config = config.model_copy(update={"geometry_backend": "torch" if device.type == "cuda" else "auto"})
    model = build_model(config).to(device)
    rng = np.random.default_rng(0)
    one = torch.from_numpy(rng.uniform(-30, 30, (1, config.num_points, 3)).astype(np.float32)).to(device)
    many = torch.from_numpy(rng.uniform(-30, 30, (batch, config.num_points, 3)).astype(np.float32)).to(device)

    def infer():
        with torch.inference_mode():
            geometry = model.geometry(one)
            with autocast(device, config.precision):
                model(one, geometry)

    model.eval()
    inference = timed(infer, device, repeats)
    geometry_only = timed(lambda: model.geometry(many), device, max(2, repeats // 2))
    model.train()
    loss_fn = PoseLoss().to(device)
    opt = torch.optim.Adam(list(model.parameters()) + list(loss_fn.parameters()), lr=1e-3)
    target = torch.zeros(batch, 3, device=device)
    geometry = model.geometry(many)

    def step():
        with autocast(device, config.precision):
            t, q = model(many, geometry)
        loss, _ = loss_fn(t, q, target, target)
        opt.zero_grad()
        loss.backward()
        opt.step()

    train_step = timed(step, device, max(2, repeats // 2))
    out = {"parameters": parameter_count(model), "num_points": config.num_points, "batch": batch,
           "precision": config.precision, "inference_ms_per_scan": 1e3 * inference,
           "geometry_ms_per_scan_batched": 1e3 * geometry_only / batch,
           "train_step_ms_per_scan": 1e3 * train_step / batch}
    if device.type == "cuda":
        out["peak_memory_mb"] = torch.cuda.max_memory_allocated(device) / 2 ** 20
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--batch", type=int, default=32)
    args = parser.parse_args()
    device = torch.device(args.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        print(json.dumps({"cuda": False}))
        return
    result = {"device": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu",
              "torch": str(torch.__version__)}
    result["default"] = measure(PointLocConfig(sa_radii=TOWN_RADII), device, args.batch, args.repeats)
    result["paper"] = measure(paper_config(), device, args.batch, args.repeats)
    result["paper_bf16"] = measure(paper_config(precision="bf16"), device, args.batch, args.repeats)
    base = result["default"]["inference_ms_per_scan"]
    result["ratios_to_default_inference"] = {
        k: result[k]["inference_ms_per_scan"] / base for k in ("default", "paper", "paper_bf16")}
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
