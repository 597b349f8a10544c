"""Error with and without deskewing on a motion-distorted simulated town; prints JSON.

    OMP_NUM_THREADS=2 .venv/bin/python benchmarks/deskew.py [--methods icp-tracking,kiss] \
        [--traversals 3] [--route-length-m 150] [--azimuth-steps 600] [--seed 0]

The town is rendered with `rolling_shutter: true` (each 0.1 s sweep cast from the moving sensor,
points in the sensor frame of their firing time, per-point times carried), every 10 Hz frame kept
(`keep_every: 1`, as a real bag). Each method is fitted once on the map traversals and run over
the query traversals twice, with `deskew: true` and `deskew: false`; also `icp` (single-shot, no
deskewing) as a reference. The map is built from the distorted map scans in both cases (the icp
map builder does not deskew). Errors are T_world_sensor at the scan stamp (the sweep's start).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "plugins"))

from locbench.errors import LocalizerError  # noqa: E402
from locbench.plugins import get_registry  # noqa: E402
from locbench.runner import build_fit_context  # noqa: E402
from locbench.registry import DatasetOptions  # noqa: E402

_spec = importlib.util.spec_from_file_location("classical_accuracy", Path(__file__).with_name("classical_accuracy.py"))
classical_accuracy = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(classical_accuracy)


def run_queries(localizer, queries) -> dict:
    t_err, r_err, failed, latency = [], [], 0, []
    for seq in queries:
        localizer.reset(seq)
        for frame in seq:
            start = time.perf_counter()
            try:
                pose = localizer.localize(frame.cloud)
            except LocalizerError:
                failed += 1
                continue
            finally:
                latency.append(time.perf_counter() - start)
            t, r = classical_accuracy.pose_errors(pose.matrix, frame.pose.matrix)
            t_err.append(t)
            r_err.append(r)
    return {**classical_accuracy.summary(np.array(t_err), np.array(r_err)), "failed_frames": failed,
            "latency_median_ms": round(1000 * float(np.median(latency)), 2)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--methods", default="icp-tracking,kiss")
    ap.add_argument("--traversals", type=int, default=3)
    ap.add_argument("--route-length-m", type=float, default=150.0)
    ap.add_argument("--azimuth-steps", type=int, default=600)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    params = {"rolling_shutter": True, "keep_every": 1, "min_spacing_m": 0.0, "traversals": args.traversals,
              "route_length_m": args.route_length_m, "azimuth_steps": args.azimuth_steps}
    registry = get_registry()
    dataset = registry.open_dataset("synthetic-town", DatasetOptions(size="quick", seed=args.seed, progress=False,
                                                                     params=params))
    maps, queries = dataset.split("map"), dataset.split("query")
    speeds = [dataset.sequences[s.name].metadata.get("speed_mps") for s in queries]
    report = {"world": "synthetic-town", "params": params, "seed": args.seed,
              "map_frames": sum(len(s) for s in maps), "query_frames": sum(len(s) for s in queries),
              "query_speed_mps": speeds, "sweep_period_s": dataset.metadata.get("sweep_period_s"),
              "methods": {}}
    for name in ["icp"] + args.methods.split(","):
        localizer = registry.create(name, {})
        with tempfile.TemporaryDirectory() as work:
            localizer.fit(maps, build_fit_context(dataset, Path(work), seed=args.seed, progress=False))
        variants = {"no deskew": False} if name == "icp" else {"deskew": True, "no deskew": False}
        for label, deskew in variants.items():
            if name != "icp":
                localizer.config.deskew = deskew
            entry = run_queries(localizer, queries)
            report["methods"][f"{name} ({label})"] = entry
            print(json.dumps({f"{name} ({label})": entry}), file=sys.stderr, flush=True)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
