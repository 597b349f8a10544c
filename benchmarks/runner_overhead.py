"""Runner overhead per frame, against the bare localize() loop timed in the same run.

Prints JSON. The runner's bookkeeping per frame (timing, pose validation, diagnostics, candidate
capture, the record) is compared with a loop that only calls localize() on the same in-memory
scans, with a constant-answer localizer so that the localizer itself costs almost nothing. The
target is overhead <= 2 % of the fastest real method's time per frame (passed in, or measured here
on Scan Context with the tiny dataset).

    python benchmarks/runner_overhead.py [--frames 2000] [--fastest-ms X]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np


def main() -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--fastest-ms", type=float, default=None,
                        help="fastest real method's ms per frame (default: measure scancontext here)")
    args = parser.parse_args()

    from locbench.runner import build_fit_context, run_sequence
    from locbench.testing import tiny_dataset
    from locbench.types import Sequence
    from locbench_baselines.mean_pose import MeanPoseConfig, MeanPoseLocalizer

    dataset = tiny_dataset(0, map_frames=24, query_frames=64)
    query = dataset.split("query")[0]
    clouds = [query[i].points for i in range(len(query))]
    n = args.frames
    poses = np.repeat(query.frame_poses[:1], n, axis=0)
    # Scans are served from memory, so the figure is the runner's own cost, not disk I/O.
    seq = Sequence("bench", poses, np.arange(n) * 0.1, lambda j: clouds[j % len(clouds)],
                   metadata={"environment": "outdoor"})
    localizer = MeanPoseLocalizer(MeanPoseConfig())
    localizer.fit(dataset.split("map"), build_fit_context(dataset, Path(os.getcwd())))

    def load_seconds() -> float:
        start = time.perf_counter()
        for i in range(n):
            seq[i]
        return time.perf_counter() - start

    def bare() -> float:
        """ms per frame of load + localize() alone."""
        start = time.perf_counter()
        for i in range(n):
            localizer.localize(seq[i].cloud)
        return (time.perf_counter() - start) / n * 1000.0

    def through_runner() -> float:
        """ms per frame of run_sequence (load + localize + bookkeeping)."""
        start = time.perf_counter()
        run_sequence(localizer, seq, timeout_s=120.0)
        return (time.perf_counter() - start) / n * 1000.0

    load_ms = statistics.median(load_seconds() for _ in range(args.repeats)) / n * 1000.0
    bare_ms = statistics.median(bare() for _ in range(args.repeats))
    runner_ms = statistics.median(through_runner() for _ in range(args.repeats))
    overhead_ms = max(0.0, runner_ms - bare_ms)

    fastest_ms, fastest_name = args.fastest_ms, "given"
    if fastest_ms is None:
        from locbench.plugins import get_registry

        sc = get_registry().create("scancontext", {})
        sc.fit(dataset.split("map"), build_fit_context(dataset, Path(os.getcwd())))
        times = []
        for c in clouds[:32]:
            t0 = time.perf_counter()
            sc.localize(query[0].cloud.__class__(c, 0.0))
            times.append((time.perf_counter() - t0) * 1000.0)
        fastest_ms, fastest_name = statistics.median(times), "scancontext (tiny dataset)"
    result = {
        "benchmark": "runner_overhead",
        "frames": n,
        "repeats": args.repeats,
        "threads": int(os.environ.get("OMP_NUM_THREADS", os.cpu_count() or 1)),
        "scan_loading_ms_per_frame": load_ms,
        "bare_load_and_localize_ms_per_frame": bare_ms,
        "runner_ms_per_frame": runner_ms,
        "overhead_ms_per_frame": overhead_ms,
        "fastest_method": fastest_name,
        "fastest_method_ms_per_frame": fastest_ms,
        "overhead_share_of_fastest": overhead_ms / fastest_ms if fastest_ms else None,
        "target_share": 0.02,
    }
    result["meets_target"] = result["overhead_share_of_fastest"] is not None and \
        result["overhead_share_of_fastest"] <= 0.02
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
