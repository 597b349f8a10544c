"""Retrieval localizers on a dataset: accuracy, place recognition and latency split.

For each method: fit on the map split (or load a saved fit with --state-dir), localize every
--stride-th frame of the query split, and print one JSON object with
- place recognition (locbench.metrics.place_recognition_recall at the dataset's recall radius):
  recall@1, recall@1%, recall@N;
- pose errors: translation (m) and rotation (deg) mean / median / p90;
- the map frames' spacing (median distance between consecutive map frames, m);
- latency per query: descriptor_ms and search_ms medians (from frame_diagnostics) and the whole
  localize() call;
- storage_bytes and fit seconds;
- with --scale N: search latency against a database padded to N entries with synthetic entries
  (vlad: random unit 256-d vectors; scancontext: map entries with shuffled sectors and noise), the
  same real query descriptors, timed in the same run as the real-size search (ratio reported).

Usage: nice .venv/bin/python benchmarks/retrieval.py --dataset synthetic-town --size quick \
           --methods scancontext vlad [--stride 2] [--scale 100000] [--set vlad.max_train_seconds=60]
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "plugins"))

from locbench.environments import recall_radius_m  # noqa: E402
from locbench.metrics import place_recognition_recall  # noqa: E402
from locbench.runner import build_fit_context  # noqa: E402
from locbench.registry import DatasetOptions, Registry  # noqa: E402
from locbench.types import PointCloud  # noqa: E402
from locbench_retrieval.common import required_candidate_count  # noqa: E402


def _registry() -> Registry:
    from locbench.plugins import get_registry

    registry = get_registry()
    if "scancontext" not in registry.localizers:  # locbench installed before plugins/ existed
        from locbench_retrieval import plugin

        plugin.locbench_register_localizers(registry)
    return registry


def _rotation_deg(a: np.ndarray, b: np.ndarray) -> float:
    cos = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2
    return math.degrees(math.acos(max(-1.0, min(1.0, cos))))


def _stats(values: list[float]) -> dict:
    v = np.asarray(values, dtype=np.float64)
    if len(v) == 0:
        return {}
    return {"mean": round(float(v.mean()), 4), "median": round(float(np.median(v)), 4),
            "p90": round(float(np.percentile(v, 90)), 4)}


def _pad_database(localizer, method: str, size: int, rng: np.random.Generator):
    """A copy of the fitted database padded with synthetic entries to `size` entries."""
    from locbench_retrieval.database import DescriptorDatabase
    from locbench_retrieval.scancontext import ring_key

    real = localizer.database
    extra = size - len(real)
    if extra <= 0:
        return real
    pick = rng.integers(0, len(real), extra)
    poses = np.concatenate([real.poses, real.poses[pick]])
    if method == "scancontext":
        grids = real.extras["scan_context"][pick]
        grids = grids[:, :, rng.permutation(grids.shape[2])] * rng.uniform(0.8, 1.2, (extra, 1, 1))
        grids = grids.astype(np.float32)
        all_grids = np.concatenate([real.extras["scan_context"], grids])
        return DescriptorDatabase(ring_key(all_grids), poses, extras={"scan_context": all_grids},
                                  backend=localizer.config.search_backend)
    noise = rng.standard_normal((extra, real.dim)).astype(np.float32)
    noise /= np.linalg.norm(noise, axis=1, keepdims=True)
    return DescriptorDatabase(np.concatenate([real.descriptors, noise]), poses,
                              backend=localizer.config.search_backend)


def evaluate(method: str, overrides: dict, dataset, args, registry: Registry) -> dict:
    spec = registry.localizer(method)
    config = spec.make_config(overrides)
    localizer = registry.create(spec, config)
    logger = logging.getLogger("retrieval-bench")
    t0 = time.perf_counter()
    if args.state_dir and (Path(args.state_dir) / method / "state.json").is_file():
        localizer.load(Path(args.state_dir) / method)
        fit_s, fitted_now = time.perf_counter() - t0, False
    else:
        with tempfile.TemporaryDirectory() as work:
            localizer.fit(dataset.split("map"), build_fit_context(dataset, Path(work), seed=args.seed))
        fit_s, fitted_now = time.perf_counter() - t0, True
        if args.state_dir:
            out = Path(args.state_dir) / method
            out.mkdir(parents=True, exist_ok=True)
            localizer.save(out)
    map_positions = localizer.database.positions
    spacing = float(np.median(np.concatenate([
        np.linalg.norm(np.diff(s.frame_poses[:, :3, 3], axis=0), axis=1) for s in dataset.split("map")])))
    radius = recall_radius_m(dataset.metadata, dataset.environment)
    t_err, r_err, cand_positions, truth, desc_ms, search_ms, total_ms, failures = [], [], [], [], [], [], [], 0
    query_descriptor_inputs = []
    for seq in dataset.split("query"):
        localizer.reset(seq)
        gt = seq.frame_poses
        for i in range(0, len(seq), args.stride):
            frame = seq[i]
            start = time.perf_counter()
            try:
                pose = localizer.localize(PointCloud(frame.points, frame.timestamp))
            except Exception as exc:  # a failed frame counts as a miss
                failures += 1
                cand_positions.append(None)
                truth.append(gt[i, :3, 3])
                logger.warning("%s frame %d: %s", seq.name, i, exc)
                continue
            total_ms.append(1e3 * (time.perf_counter() - start))
            diag = localizer.frame_diagnostics()
            desc_ms.append(diag["descriptor_ms"])
            search_ms.append(diag["search_ms"])
            t_err.append(float(np.linalg.norm(pose.translation - gt[i, :3, 3])))
            r_err.append(_rotation_deg(pose.matrix, gt[i]))
            cand_positions.append(np.array([c.pose.translation for c in localizer.last_candidates()]))
            truth.append(gt[i, :3, 3])
            if len(query_descriptor_inputs) < args.scale_queries:
                query_descriptor_inputs.append(frame.points)
    recall = place_recognition_recall(cand_positions, np.array(truth), map_positions, radius)
    result = {
        "method": method, "config_overrides": overrides, "map_frames": len(map_positions),
        "map_spacing_m_median": round(spacing, 3), "queries": len(truth), "failures": failures,
        "place_recognition": recall, "translation_error_m": _stats(t_err), "rotation_error_deg": _stats(r_err),
        "latency_ms": {"descriptor_median": round(float(np.median(desc_ms)), 3),
                       "search_median": round(float(np.median(search_ms)), 3),
                       "localize_median": round(float(np.median(total_ms)), 3)},
        "storage_bytes": localizer.storage_bytes(), "fit_seconds": round(fit_s, 1), "fitted_now": fitted_now,
    }
    if getattr(localizer, "training_summary", None):
        result["training"] = localizer.training_summary
    if args.scale:
        result["scale"] = _scaled_search(localizer, method, args.scale, query_descriptor_inputs)
    return result


def _scaled_search(localizer, method: str, size: int, clouds: list[np.ndarray]) -> dict:
    """Search latency of the real database vs one padded to `size` entries, same queries, same
    run. search_ms: index search + re-ranking + building the candidate list; index_search_ms: the
    database search alone."""
    rng = np.random.default_rng(0)
    real = localizer.database
    padded = _pad_database(localizer, method, size, rng)

    def timed(database) -> tuple[float, str]:
        localizer.database = database
        times, key_times = [], []
        for points in clouds:
            localizer.candidates(PointCloud(points))
            diag = localizer.frame_diagnostics()
            times.append(diag["search_ms"])
            key_times.append(diag.get("index_search_ms", diag["search_ms"]))
        return float(np.median(times)), database.backend, float(np.median(key_times))

    try:
        timed(padded)  # builds the index once (not timed)
        real_ms, real_backend, real_key_ms = timed(real)
        padded_ms, padded_backend, padded_key_ms = timed(padded)
    finally:
        localizer.database = real
    return {"entries": len(padded), "queries": len(clouds), "backend": padded_backend,
            "search_ms_median": round(padded_ms, 3), "real_size_search_ms_median": round(real_ms, 3),
            "index_search_ms_median": round(padded_key_ms, 3),
            "real_size_index_search_ms_median": round(real_key_ms, 3),
            "candidates_returned": required_candidate_count(len(padded)),
            "real_size_backend": real_backend, "ratio_to_real_size": round(padded_ms / real_ms, 2),
            "storage_bytes_at_scale": padded.storage_bytes()}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--dataset", default="synthetic-town")
    parser.add_argument("--size", default="quick", choices=["quick", "default"])
    parser.add_argument("--methods", nargs="+", default=["scancontext", "vlad"])
    parser.add_argument("--stride", type=int, default=1, help="localize every stride-th query frame")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scale", type=int, default=0, help="also time search at this many entries")
    parser.add_argument("--scale-queries", type=int, default=30)
    parser.add_argument("--state-dir", default=None, help="save fits here / reuse saved fits")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest on shared cores)")
    parser.add_argument("--set", action="append", default=[], metavar="METHOD.KEY=VALUE",
                        help="config override, YAML value (repeatable)")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(asctime)s %(message)s")
    import yaml

    overrides: dict[str, dict] = {m: {} for m in args.methods}
    for item in args.set:
        key, _, value = item.partition("=")
        method, _, field = key.partition(".")
        overrides.setdefault(method, {})[field] = yaml.safe_load(value)
    if "vlad" in args.methods:
        import torch

        torch.set_num_threads(args.threads)
    registry = _registry()
    dataset = registry.open_dataset(args.dataset, DatasetOptions(size=args.size, seed=args.seed))
    results = [evaluate(m, overrides.get(m, {}), dataset, args, registry) for m in args.methods]
    print(json.dumps({"benchmark": "retrieval", "dataset": args.dataset, "size": args.size,
                      "stride": args.stride, "results": results}, indent=1))


if __name__ == "__main__":
    main()
