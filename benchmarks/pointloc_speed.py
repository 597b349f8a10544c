"""PointLoc speed on this machine, fast paths against the plain reference path timed in the same
run; prints JSON.

Inference, one scan (batch 1), paper config (N = 20,480) and the CPU default:
- reference: pure-PyTorch geometry (`geometry_backend: torch`), the network as trained (BatchNorm
  in eval mode), float32;
- deployed: what `PointLocPredictor` runs: open3d's geometry kernels (same indices), BatchNorm
  folded into the Linear layers, bf16 autocast for the encoder (the pose head stays float32);
  also the deployed path in float32, to separate the precision from the rest.
  `agreement` compares the poses of each fast path with the reference on the same sampled scan.
Training, scans per second (forward + backward + Adam step):
- reference: pure-PyTorch geometry inside the step, float32;
- fast: open3d geometry inside the step, bf16 (what `pointloc.train` runs);
- fast_precomputed_geometry: bf16, geometry handed over ready (as a data-loader worker or a
  per-scan cache would), i.e. the network alone.

Times are medians over repeats; thread count set and recorded.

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
from pointloc.data import PoseNormalizer, inference_sample, pose_errors
from pointloc.inference import PointLocPredictor, autocast
from pointloc.losses import PoseLoss
from pointloc.model import build_model, parameter_count
from pointloc.ops import compute_geometry

# The default config's 'auto' radii as resolved on synthetic-town's training scans (metres);
# the speed does not depend on them, a model needs numbers to be built without data.
TOWN_RADII = [7.48, 23.33, 37.22, 66.6]
CPU = torch.device("cpu")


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


def _trained_like(config: PointLocConfig) -> torch.nn.Module:
    """A model whose BatchNorm statistics are not the identity (a few training-mode passes), so
    folding them is actually exercised."""
    torch.manual_seed(0)
    model = build_model(config).train()
    xyz = torch.from_numpy(np.stack([inference_sample(scan(seed=10 + i), config.num_points) for i in range(2)]))
    with torch.no_grad():
        for _ in range(2):
            model(xyz, model.geometry(xyz))
    return model.eval()


def inference(config: PointLocConfig, repeats: int) -> dict:
    model = _trained_like(config)
    normalizer = PoseNormalizer(np.zeros(3), np.full(3, 50.0))  # street-sized translations
    raw = scan()
    xyz_np = inference_sample(raw, config.num_points)[None]
    xyz = torch.from_numpy(xyz_np)
    specs = config.layer_specs()

    def ref_geo(x=xyz):
        return compute_geometry(x, specs, "torch")

    geo = ref_geo()

    def ref_net():
        with torch.inference_mode():
            return model(xyz, geo)  # the reference: BatchNorm in eval mode, float32

    def ref_whole():
        x = torch.from_numpy(inference_sample(raw, config.num_points)[None])
        with torch.inference_mode():
            return model(x, ref_geo(x))

    with torch.inference_mode():
        t_ref, q_ref = ref_net()
    ref_poses = normalizer.decode(t_ref.numpy(), q_ref.numpy())
    out = {"reference": {"geometry_ms": 1e3 * timed(ref_geo, repeats),
                         "network_ms": 1e3 * timed(ref_net, repeats),
                         "total_ms": 1e3 * timed(ref_whole, repeats)}, "agreement": {}}
    for name, precision in (("deployed", "bf16"), ("deployed_fp32", "fp32")):
        cfg = config.model_copy(update={"precision": precision, "geometry_backend": "auto"})
        predictor = PointLocPredictor(model, normalizer, cfg, CPU)
        fast_geo = predictor.model.geometry(xyz)
        same_indices = all(torch.equal(a, b) for pa, pb in zip(fast_geo, geo) for a, b in zip(pa, pb))

        def net(p=predictor, g=fast_geo, c=cfg):
            with torch.inference_mode(), autocast(CPU, c.precision):
                return p.model(xyz, g)

        out[name] = {"geometry_ms": 1e3 * timed(lambda p=predictor: p.model.geometry(xyz), repeats),
                     "network_ms": 1e3 * timed(net, repeats),
                     "total_ms": 1e3 * timed(lambda p=predictor: p.predict(raw), repeats),
                     "precision": precision}
        t_err, r_err = pose_errors(predictor.predict_xyz(xyz_np), ref_poses)
        out["agreement"][name] = {"same_geometry_indices": bool(same_indices),
                                  "max_translation_diff_m": float(t_err.max()),
                                  "max_rotation_diff_deg": float(r_err.max()),
                                  "translation_std_m": 50.0}
        out[name]["speedup_vs_reference"] = out["reference"]["total_ms"] / out[name]["total_ms"]
    return out


def training(config: PointLocConfig, batch: int, repeats: int) -> dict:
    """Scans/s of a training step on `batch` scans, three ways (see the module docstring)."""
    xyz = torch.from_numpy(np.stack([inference_sample(scan(seed=i), config.num_points) for i in range(batch)]))
    target = torch.randn(batch, 3)
    out = {"batch": batch}
    ways = {"reference": ("torch", "fp32", False), "fast": ("auto", "bf16", False),
            "fast_precomputed_geometry": ("auto", "bf16", True)}
    for name, (backend, precision, precomputed) in ways.items():
        torch.manual_seed(0)
        cfg = config.model_copy(update={"geometry_backend": backend, "precision": precision})
        model = build_model(cfg).train()
        loss_fn = PoseLoss(0.0, 0.0)
        opt = torch.optim.Adam(list(model.parameters()) + list(loss_fn.parameters()), lr=1e-4)
        ready = model.geometry(xyz) if precomputed else None

        def step(m=model, c=cfg, r=ready, o=opt, lf=loss_fn):
            geometry = r if r is not None else m.geometry(xyz)
            with autocast(CPU, c.precision):
                t, q = m(xyz, geometry)
            loss, _ = lf(t, q, target, target * 0.1)
            o.zero_grad()
            loss.backward()
            o.step()

        seconds = timed(step, repeats)
        out[name] = {"step_s": seconds, "scans_per_s": batch / seconds, "geometry": backend,
                     "precision": precision, "geometry_in_step": not precomputed}
    for name in ("fast", "fast_precomputed_geometry"):
        out[name]["speedup_vs_reference"] = out[name]["scans_per_s"] / out["reference"]["scans_per_s"]
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--batch", type=int, default=16, help="training batch, default config")
    parser.add_argument("--paper-batch", type=int, default=4, help="training batch, paper config")
    parser.add_argument("--skip-paper", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    configs = {"default": PointLocConfig(sa_radii=TOWN_RADII)}
    if not args.skip_paper:
        configs["paper"] = paper_config()
    out: dict = {"threads": torch.get_num_threads(), "torch": str(torch.__version__),
                 "baseline": "the reference path of the same config, timed in this run",
                 "inference": {}, "training": {}}
    for name, cfg in configs.items():
        cfg = cfg.model_copy(update={"precision": "bf16"})
        out["inference"][name] = {"parameters": parameter_count(build_model(cfg)), "num_points": cfg.num_points,
                                  **inference(cfg, args.repeats)}
    out["training"]["default"] = training(configs["default"], args.batch, max(2, args.repeats // 2))
    if "paper" in configs:
        out["training"]["paper"] = training(configs["paper"], args.paper_batch, 2)
    out["ratios"] = {f"inference_{n}_speedup": v["deployed"]["speedup_vs_reference"]
                     for n, v in out["inference"].items()}
    out["ratios"].update({f"training_{n}_speedup": v["fast"]["speedup_vs_reference"]
                          for n, v in out["training"].items()})
    out["ratios"].update({f"training_{n}_precomputed_geometry_speedup":
                          v["fast_precomputed_geometry"]["speedup_vs_reference"]
                          for n, v in out["training"].items()})
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
