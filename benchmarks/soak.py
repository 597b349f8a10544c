"""Soak test (not a unit test): a few thousand frames with injected faults, through the real runner.

Faults injected, each on a fixed share of frames (seeded): the localizer raises a typed error,
raises an untyped bug, returns NaN, returns a non-orthonormal rotation, hangs past the per-frame
timeout; and the dataset serves unreadable scans (NaN points, empty scans). Prints JSON: frames
processed, failures recorded by reason against failures injected, wall time, and whether
results.json validates.

    python benchmarks/soak.py [--frames 3000] [--timeout 0.05] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

FAULTS = ("typed_error", "untyped_error", "nan_pose", "non_orthonormal", "hang", "nan_scan", "empty_scan")


def main() -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=3000)
    parser.add_argument("--fault-rate", type=float, default=0.02, help="share of frames per fault kind")
    parser.add_argument("--timeout", type=float, default=0.05, help="frame_timeout_s (s)")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    from locbench.config import StrictModel
    from locbench.errors import LocalizerError
    from locbench.plugins import load_plugins
    from locbench.results import load_results, validate_results
    from locbench.runner import RunConfig, run_benchmark
    from locbench.testing import tiny_dataset
    from locbench.types import Dataset, Pose, Sequence, Splits
    from locbench_baselines.mean_pose import MeanPoseLocalizer

    rng = np.random.default_rng(args.seed)
    plan = rng.choice(len(FAULTS) + 1, size=args.frames,
                      p=[*(args.fault_rate,) * len(FAULTS), 1 - args.fault_rate * len(FAULTS)])
    injected = Counter(FAULTS[k] for k in plan if k < len(FAULTS))
    tiny = tiny_dataset(args.seed)
    base = tiny.split("query")[0]
    clouds = [base[i].points for i in range(len(base))]
    poses = np.repeat(base.frame_poses[:1], args.frames, axis=0)
    poses[:, 0, 3] += np.linspace(0, 1, args.frames)

    def load(j: int) -> np.ndarray:
        fault = FAULTS[plan[j]] if plan[j] < len(FAULTS) else None
        if fault == "nan_scan":
            bad = clouds[j % len(clouds)].copy()
            bad[::7, 0] = np.nan
            return bad
        if fault == "empty_scan":
            return np.zeros((0, 4), np.float32)
        return clouds[j % len(clouds)]

    soak_query = Sequence("soak", poses, np.arange(args.frames) * 0.1, load,
                          metadata={"environment": "outdoor"}, sources=[f"soak frame {j}" for j in range(args.frames)])

    class FaultyConfig(StrictModel):
        pass

    class Faulty(MeanPoseLocalizer):
        """mean-pose whose answer for frame j follows the fault plan (frames identified by stamp)."""

        def localize(self, cloud):
            j = int(round(cloud.timestamp / 0.1))
            fault = FAULTS[plan[j]] if plan[j] < len(FAULTS) else None
            if fault == "typed_error":
                raise LocalizerError("injected: no convergence")
            if fault == "untyped_error":
                raise ZeroDivisionError("injected bug")
            if fault == "nan_pose":
                return Pose(np.full((4, 4), np.nan))
            if fault == "non_orthonormal":
                m = np.eye(4)
                m[0, 0] = 1.5
                return Pose(m)
            if fault == "hang":
                time.sleep(args.timeout * 20)
            return super().localize(cloud)

    registry = load_plugins(autoload=False).registry
    registry.add_localizer("faulty", Faulty, FaultyConfig)
    registry.add_dataset("soak", lambda options: Dataset(
        "soak", {**tiny.sequences, "soak": soak_query}, Splits(tiny.splits.map, (), ("soak",)), dict(tiny.metadata)))

    out = args.out or Path(tempfile.mkdtemp(prefix="locbench-soak-")) / "run"
    config = RunConfig(dataset="soak", methods=["faulty", "mean-pose"], frame_timeout_s=args.timeout,
                       warmup_frames=0, reports=False, cache_dir=str(out.parent / "cache"))
    start = time.perf_counter()
    run_benchmark(config, registry=registry, out_dir=out, progress=False)
    wall = time.perf_counter() - start
    results = load_results(out)
    faulty = results["methods"]["faulty"]["summary"]
    mean_pose = results["methods"]["mean-pose"]["summary"]
    expected_failures = sum(injected.values())
    report = {
        "benchmark": "soak",
        "frames_planned": args.frames,
        "frames_processed": faulty["frames"] + mean_pose["frames"],
        "faults_injected_per_method": dict(injected),
        "faulty_failed_frames": faulty["failed_frames"],
        "faulty_failure_reasons": faulty["failure_reasons"],
        "mean_pose_failed_frames": mean_pose["failed_frames"],
        "mean_pose_failure_reasons": mean_pose["failure_reasons"],
        "every_injected_fault_recorded": faulty["failed_frames"] == expected_failures
        and mean_pose["failed_frames"] == injected["nan_scan"] + injected["empty_scan"],
        "wall_seconds": wall,
        "results_json_problems": validate_results(results),
        "results_json_valid": not validate_results(results),
        "run_dir": str(out),
    }
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
