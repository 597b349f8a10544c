"""Time the generation of a simulated world and print JSON (seconds, scans/s, points, disk).

    .venv/bin/python benchmarks/sim_generate.py synthetic-town --size default
Generates into a fresh temporary cache (so it always measures a full generation) and removes it.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("world", choices=["synthetic-town", "synthetic-room"])
    parser.add_argument("--size", default="default", choices=["quick", "default"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--keep", action="store_true", help="keep the generated folder")
    args = parser.parse_args()

    from locbench.sim.worlds import world_folder

    cache = Path(tempfile.mkdtemp(prefix="locbench-simbench-"))
    cpu0, wall0 = time.process_time(), time.perf_counter()
    folder, _ = world_folder(args.world, size=args.size, seed=args.seed, cache_dir=cache)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    manifest = json.loads((folder / "dataset.json").read_text())
    scans = sum(m["metadata"]["scans"] for m in manifest["sequences"].values())
    disk = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    print(json.dumps({
        "world": args.world, "size": args.size, "seed": args.seed, "cpu_count": os.cpu_count(),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "wall_s": round(wall, 2), "process_cpu_s": round(cpu, 2), "scans": scans,
        "scans_per_s": round(scans / wall, 1),
        "points_per_scan_mean": round(manifest["metadata"]["points_per_scan_mean"]),
        "disk_mb": round(disk / 1e6, 1),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "folder": str(folder) if args.keep else None}, indent=1))
    if not args.keep:
        shutil.rmtree(cache, ignore_errors=True)


if __name__ == "__main__":
    main()
