"""Accuracy, convergence and per-frame latency of the classical methods on a dataset; prints JSON.

    .venv/bin/python benchmarks/classical_accuracy.py --dataset synthetic-town --size quick \
        --methods icp,icp-tracking,kiss,kiss-odometry [--stride 1] [--config icp.num_threads=2]

Fits each method on the map split (retrieval and `icp` included), localizes every `stride`-th frame
of each query sequence (sequential methods see every frame), and reports per method: translation
(m) / rotation (deg) error median, mean, p95; share of frames within 0.5 m & 2 deg; share marked
converged (`converged` diagnostic); share of frames that raised LocalizerError; latency median /
p95 in ms; fixes per frame (kiss); smoothed-trajectory mean error (kiss); fit seconds; storage MB.
Latencies depend on the machine's load: compare methods only within one run.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# The script's own folder comes first on sys.path; drop it, since benchmarks/pointloc.py would
# shadow the `pointloc` package. Add plugins/ in case the editable install predates them.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "plugins"))

from locbench.errors import LocalizerError  # noqa: E402
from locbench.plugins import get_registry  # noqa: E402
from locbench.runner import build_fit_context  # noqa: E402
from locbench.registry import DatasetOptions  # noqa: E402


def pose_errors(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    d = np.linalg.inv(truth) @ estimate
    angle = np.degrees(np.arccos(np.clip((np.trace(d[:3, :3]) - 1) / 2, -1, 1)))
    return float(np.linalg.norm(d[:3, 3])), float(angle)


def summary(t: np.ndarray, r: np.ndarray) -> dict:
    if len(t) == 0:
        return {}
    return {"t_median_m": round(float(np.median(t)), 4), "t_mean_m": round(float(np.mean(t)), 4),
            "t_p95_m": round(float(np.percentile(t, 95)), 4),
            "r_median_deg": round(float(np.median(r)), 4), "r_mean_deg": round(float(np.mean(r)), 4),
            "within_0.5m_2deg": round(float(np.mean((t <= 0.5) & (r <= 2.0))), 4)}


def parse_overrides(items: list[str]) -> dict[str, dict]:
    out: dict[str, dict] = {}
    for item in items:
        key, _, value = item.partition("=")
        method, _, field = key.partition(".")
        out.setdefault(method, {})[field] = json.loads(value) if value[:1] in "[{0123456789-tfn" else value
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--dataset", default="synthetic-town")
    ap.add_argument("--size", default="quick")
    ap.add_argument("--methods", default="icp,icp-tracking,kiss,kiss-odometry")
    ap.add_argument("--stride", type=int, default=1, help="single-shot: every k-th query frame")
    ap.add_argument("--max-queries", type=int, default=None, help="use only the first N query sequences")
    ap.add_argument("--config", action="append", default=[], help="METHOD.FIELD=JSON override")
    args = ap.parse_args()
    overrides = parse_overrides(args.config)

    registry = get_registry()
    dataset = registry.open_dataset(args.dataset, DatasetOptions(size=args.size, progress=False))
    maps, queries = dataset.split("map"), dataset.split("query")[: args.max_queries]
    report = {"dataset": args.dataset, "size": args.size, "map_frames": sum(len(s) for s in maps),
              "query_frames": sum(len(s) for s in queries), "methods": {}}
    for name in args.methods.split(","):
        spec = registry.localizer(name)
        loc = registry.create(spec, overrides.get(name, {}))
        with tempfile.TemporaryDirectory() as work:
            start = time.perf_counter()
            loc.fit(maps, build_fit_context(dataset, Path(work), progress=False))
            fit_s = time.perf_counter() - start
        t_err, r_err, latency, converged, failures, frames = [], [], [], [], 0, 0
        smoothed_t, fixes = [], 0
        for seq in queries:
            loc.reset(seq)
            step = 1 if loc.sequential else args.stride
            for i in range(0, len(seq), step):
                frame = seq[i]
                frames += 1
                start = time.perf_counter()
                try:
                    pose = loc.localize(frame.cloud)
                except LocalizerError:
                    latency.append(time.perf_counter() - start)
                    failures += 1
                    continue
                latency.append(time.perf_counter() - start)
                diag = loc.frame_diagnostics()
                converged.append(bool(diag.get("converged", True)))
                fixes += bool(diag.get("fix", False))
                t, r = pose_errors(pose.matrix, frame.pose.matrix)
                t_err.append(t)
                r_err.append(r)
            outputs = loc.sequence_outputs()
            if "smoothed_poses" in outputs:
                sm = outputs["smoothed_poses"]
                ok = np.isfinite(sm[:, 0, 0])
                smoothed_t += list(np.linalg.norm(sm[ok, :3, 3] - seq.frame_poses[ok, :3, 3], axis=1))
        entry = {"frames": frames, **summary(np.array(t_err), np.array(r_err)),
                 "converged_share": round(float(np.mean(converged)), 4) if converged else None,
                 "failed_share": round(failures / max(frames, 1), 4),
                 "latency_median_ms": round(1000 * float(np.median(latency)), 2),
                 "latency_p95_ms": round(1000 * float(np.percentile(latency, 95)), 2),
                 "fit_s": round(fit_s, 2), "storage_mb": round(loc.storage_bytes() / 1e6, 3)}
        if smoothed_t:
            entry["smoothed_t_mean_m"] = round(float(np.mean(smoothed_t)), 4)
            entry["fixes_per_frame"] = round(fixes / max(frames, 1), 4)
        report["methods"][name] = entry
        print(json.dumps({name: entry}), file=sys.stderr, flush=True)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
