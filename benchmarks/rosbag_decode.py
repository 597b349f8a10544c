"""Bag decode speed against reading the same scans from the folder layout; prints JSON.

    .venv/bin/python benchmarks/rosbag_decode.py [--scans 200] [--points 50000] [--repeats 3]

Writes `--scans` scans of `--points` points (x, y, z, intensity float32, ring uint16, Ouster-style
uint32 ns per-point time: 24 bytes a point) as a ROS 1 bag, a ROS 2 sqlite3 bag and a ROS 2 mcap
bag, and as the folder layout twice (`.npy` records with time, as `datasets convert` writes them,
and plain `.bin` rows without time). Times, per layout: `open_s` (the rosbag loader's index pass:
topics, header stamps, poses; the folder loader's listing) and the frames read in order through
`Sequence[i]` (decode + validation, the way the runner reads them), best of `--repeats` runs after
one untimed warm-up pass (so the page cache holds the files in every case). `scans_per_s` is over
the timed pass; `vs_folder_npy` divides by the .npy folder's rate measured in the same run. The
target of issue 20: >= 200 scans/s of 50k points on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from locbench.datasets.common import xyzrpy_to_matrix
from locbench.datasets.folder import load_folder, write_folder_dataset
from locbench.datasets.rosbag import load_rosbag
from locbench.datasets.rosbag_writer import write_rosbag
from locbench.types import Dataset, Sequence, Splits


def synthetic_sequence(scans: int, points: int, seed: int) -> Sequence:
    rng = np.random.default_rng(seed)
    clouds = [rng.uniform(-80, 80, (points, 4)).astype(np.float32) for _ in range(scans)]
    times = [np.sort(rng.uniform(0, 0.1, points)) for _ in range(scans)]
    poses = np.stack([xyzrpy_to_matrix((1.5 * k, 0, 0, 0, 0, 0.01 * k)) for k in range(scans)])
    return Sequence("drive", poses, 1.7e9 + 0.1 * np.arange(scans), lambda j: (clouds[j], times[j]))


def time_reads(open_dataset, repeats: int) -> dict:
    start = time.perf_counter()
    dataset = open_dataset()
    open_s = time.perf_counter() - start
    seq = next(iter(dataset.sequences.values()))
    for i in range(len(seq)):  # warm-up: page cache, lazily opened readers
        seq[i]
    best = np.inf
    points = 0
    for _ in range(repeats):
        start = time.perf_counter()
        points = sum(len(seq[i].points) for i in range(len(seq)))
        best = min(best, time.perf_counter() - start)
    return {"open_s": round(open_s, 3), "read_s": round(best, 3), "scans": len(seq),
            "scans_per_s": round(len(seq) / best, 1), "points_per_s_millions": round(points / best / 1e6, 1)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scans", type=int, default=200)
    ap.add_argument("--points", type=int, default=50_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    seq = synthetic_sequence(args.scans, args.points, args.seed)
    report = {"scans": args.scans, "points_per_scan": args.points, "bytes_per_point": 24, "seed": args.seed,
              "cpu": platform.processor() or platform.machine(), "layouts": {}}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        dataset = Dataset("bench", {"drive": seq}, Splits(("drive",)), {"environment": "outdoor"})
        write_folder_dataset(dataset, root / "folder-npy")
        bin_seq = Sequence("drive", seq.poses, seq.timestamps, lambda j: seq[j].points)
        write_folder_dataset(Dataset("bench", {"drive": bin_seq}, Splits(("drive",)), {}), root / "folder-bin")
        layouts = {"folder .npy (with time)": lambda: load_folder(root / "folder-npy"),
                   "folder .bin (no time)": lambda: load_folder(root / "folder-bin")}
        for storage in ("ros1", "sqlite3", "mcap"):
            path = root / ("drive.bag" if storage == "ros1" else f"drive-{storage}")
            write_rosbag(path, seq, storage=storage, point_time="uint32_ns", with_ring=True)
            layouts[f"rosbag {storage}"] = lambda path=path: load_rosbag(path)
        for name, opener in layouts.items():
            report["layouts"][name] = time_reads(opener, args.repeats)
        base = report["layouts"]["folder .npy (with time)"]["scans_per_s"]
        for entry in report["layouts"].values():
            entry["vs_folder_npy"] = round(entry["scans_per_s"] / base, 3)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
