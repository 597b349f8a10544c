"""Exact top-k search: KD-trees (scipy cKDTree, scikit-learn KDTree) against brute force.

Prints one JSON object: for each descriptor kind, dimension and database size, each backend's
build time and per-query latency (single queries, as localize() issues them, and batched), and
the ratio of each backend's single-query latency to brute force timed in the same run.

Descriptor kinds:
- "uniform": i.i.d. Gaussian rows, L2-normalised (the worst case for trees).
- "trajectory": rows that vary smoothly with a 2-D position along a loop plus small noise, then
  L2-normalised: a low intrinsic dimension, like descriptors of a driven route.

Usage: nice .venv/bin/python benchmarks/retrieval_database.py [--sizes 1000 10000 100000]
       [--dims 256 20] [--queries 30] [--k 25]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "plugins"))

from locbench_retrieval.database import BACKENDS, DescriptorDatabase, choose_backend  # noqa: E402


def make_descriptors(kind: str, size: int, dim: int, rng: np.random.Generator) -> np.ndarray:
    if kind == "uniform":
        x = rng.standard_normal((size, dim)).astype(np.float32)
    else:
        s = rng.uniform(0.0, 2 * np.pi, size)
        position = np.stack([np.cos(s), np.sin(s), rng.normal(0, 0.02, size)], axis=1)
        freqs = rng.normal(0, 3.0, (3, dim))
        phases = rng.uniform(0, 2 * np.pi, dim)
        x = (np.cos(position @ freqs + phases) + rng.normal(0, 0.05, (size, dim))).astype(np.float32)
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def time_backend(db: DescriptorDatabase, queries: np.ndarray, k: int, budget_s: float) -> dict:
    t0 = time.perf_counter()
    db.search(queries[0], k)  # builds the index
    build_s = time.perf_counter() - t0
    singles = []
    start = time.perf_counter()
    for q in queries:
        t = time.perf_counter()
        db.search(q, k)
        singles.append(time.perf_counter() - t)
        if time.perf_counter() - start > budget_s and len(singles) >= 5:
            break
    t = time.perf_counter()
    _, batch_idx = db.search(queries, k)
    batched = (time.perf_counter() - t) / len(queries)
    return {"build_s": round(build_s, 4), "single_query_ms_median": round(1e3 * float(np.median(singles)), 4),
            "batched_query_ms": round(1e3 * batched, 4), "single_queries_timed": len(singles),
            "_indices": batch_idx}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sizes", type=int, nargs="+", default=[1_000, 10_000, 100_000])
    parser.add_argument("--dims", type=int, nargs="+", default=[256, 20])
    parser.add_argument("--kinds", nargs="+", default=["uniform", "trajectory"])
    parser.add_argument("--queries", type=int, default=30)
    parser.add_argument("--k", type=int, default=25)
    parser.add_argument("--budget-s", type=float, default=3.0, help="time cap per backend for single queries")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    rows = []
    for kind in args.kinds:
        for dim in args.dims:
            for size in args.sizes:
                data = make_descriptors(kind, size + args.queries, dim, rng)
                base, queries = data[:size], data[size:]
                poses = np.broadcast_to(np.eye(4), (size, 4, 4))
                row = {"kind": kind, "dim": dim, "size": size, "k": args.k,
                       "auto_choice": choose_backend(size, dim)}
                reference = None
                for backend in BACKENDS:
                    db = DescriptorDatabase(base, poses, backend=backend)
                    stats = time_backend(db, queries, args.k, args.budget_s)
                    idx = stats.pop("_indices")
                    if reference is None:
                        reference = idx
                    stats["same_top1_as_brute"] = float(np.mean(idx[:, 0] == reference[:, 0]))
                    row[backend] = stats
                brute = row["brute"]["single_query_ms_median"]
                for backend in BACKENDS:
                    row[backend]["single_ratio_to_brute"] = round(row[backend]["single_query_ms_median"] / brute, 3)
                row["fastest_single"] = min(BACKENDS, key=lambda b: row[b]["single_query_ms_median"])
                rows.append(row)
                print(json.dumps(row), file=sys.stderr, flush=True)
    print(json.dumps({"benchmark": "retrieval_database", "results": rows}, indent=1))


if __name__ == "__main__":
    main()
