"""What the trust measures cost (not a unit test): hashing scan content for the fit-cache key, and
running each method in its own process. Prints JSON.

    python benchmarks/verdict_costs.py                      # default town (generated if missing)
    python benchmarks/verdict_costs.py --size quick --repeats 3
    sudo sh -c 'sync; echo 3 > /proc/sys/vm/drop_caches' && python benchmarks/verdict_costs.py  # cold disk

Hashing: `data_fingerprint` of the map + validation splits with an empty content-hash store (cold:
every scan file read) and again with the store filled (warm: one stat per file), and of all three
splits warm (the run's `dataset_fingerprint`); beside the old key's names/poses-only fingerprint.
Isolation: `locbench run --methods mean-pose,scancontext --quick --max-frames 5`, in-process and
isolated, alternating `--repeats` times in fresh processes; the per-method cost is the difference
of the medians divided by the number of methods. Both are measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def hashing(size: str) -> dict:
    from locbench.plugins import load_plugins
    from locbench.registry import DatasetOptions
    from locbench.runner.fitcache import ContentHashStore, data_fingerprint

    dataset = load_plugins().registry.open_dataset("synthetic-town", DatasetOptions(size=size, progress=False))
    root = Path(tempfile.mkdtemp(prefix="locbench-hash-"))
    out = {"world": f"synthetic-town {size}", "scans": sum(len(s) for s in dataset.sequences.values()),
           "fit_scans": sum(len(s) for role in ("map", "validation") for s in dataset.split(role))}
    for label in ("cold", "warm"):
        start = time.perf_counter()
        data_fingerprint(dataset, ContentHashStore(root))
        out[f"map_validation_{label}_s"] = round(time.perf_counter() - start, 3)
    start = time.perf_counter()
    data_fingerprint(dataset, ContentHashStore(root), roles=("map", "validation", "query"))
    out["all_splits_after_fit_splits_s"] = round(time.perf_counter() - start, 3)
    start = time.perf_counter()
    data_fingerprint(dataset, ContentHashStore(root), roles=("map", "validation", "query"))
    out["all_splits_warm_s"] = round(time.perf_counter() - start, 3)
    start = time.perf_counter()
    dataset.fingerprint(("map", "validation"))
    out["names_and_poses_only_s"] = round(time.perf_counter() - start, 5)
    return out


def isolation(repeats: int) -> dict:
    methods = "mean-pose,scancontext"
    times: dict[str, list[float]] = {"in-process": [], "isolated": []}
    with tempfile.TemporaryDirectory() as tmp:
        for mode in ("in-process", "isolated"):  # one untimed run each: world and fits cached
            _run(Path(tmp), methods, mode, "warm")
        for k in range(repeats):
            for mode in ("in-process", "isolated"):
                start = time.perf_counter()
                _run(Path(tmp), methods, mode, str(k))
                times[mode].append(time.perf_counter() - start)
    medians = {mode: statistics.median(v) for mode, v in times.items()}
    per_method = (medians["isolated"] - medians["in-process"]) / len(methods.split(","))
    return {"command": f"locbench run --methods {methods} --quick --max-frames 5", "repeats": repeats,
            "seconds": {m: [round(t, 2) for t in v] for m, v in times.items()},
            "median_s": {m: round(t, 2) for m, t in medians.items()},
            "isolation_cost_per_method_s": round(per_method, 2)}


def _run(tmp: Path, methods: str, mode: str, label: str) -> None:
    config = tmp / f"{mode}.yaml"
    config.write_text(f"isolate: {'true' if mode == 'isolated' else 'false'}\nreports: false\n")
    subprocess.run([sys.executable, "-m", "locbench.cli", "run", "--config", str(config), "--methods", methods,
                    "--quick", "--max-frames", "5", "--no-progress", "--out", str(tmp / f"{mode}-{label}")],
                   check=True, capture_output=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", choices=("quick", "default"), default="default")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip", choices=("hashing", "isolation"), action="append", default=[])
    args = parser.parse_args()
    report: dict = {}
    if "hashing" not in args.skip:
        report["hashing"] = hashing(args.size)
    if "isolation" not in args.skip:
        report["isolation"] = isolation(args.repeats)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
