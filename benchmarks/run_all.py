"""Run every benchmark script in this folder and write one JSON with all their figures.

Each `benchmarks/*.py` (but this one) is run as its own process with a fixed thread count and
must print one JSON object on stdout; its figures carry their own baseline ratios (each script
times its reference in the same run). A script that fails or runs past its time limit is
recorded with its error; the others still run.

    python benchmarks/run_all.py [--out benchmarks/results.json] [--threads 2] [--only a,b] [--skip c]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

HERE = Path(__file__).resolve().parent
NOT_BENCHMARKS = {"run_all"}

# Arguments that keep the whole suite within about 15 minutes on 2 cores. Each script's own
# defaults are the fuller measurement; run a script by hand for those.
SUITE_ARGS: dict[str, list[str]] = {
    "sim_generate": ["synthetic-town", "--size", "quick"],
    # Both methods at 100k entries; vlad trains 40 s (its latency, not its accuracy, is the figure).
    "retrieval": ["--size", "quick", "--methods", "scancontext", "vlad", "--scale", "100000",
                  "--threads", "2", "--set", "vlad.max_train_seconds=40"],
    "retrieval_database": ["--queries", "20", "--budget-s", "2"],
    "classical_speed": ["--size", "quick", "--frames", "20", "--kiss-frames", "40"],
    "classical_accuracy": ["--size", "quick", "--methods", "icp,kiss", "--stride", "2"],
    "scaling": ["--methods", "mean-pose,scancontext,pointloc", "--sizes", "250,500,1000", "--queries", "6"],
    "pointloc_speed": ["--repeats", "3"],
    "soak": ["--frames", "2000"],
    "runner_overhead": ["--frames", "1000"],
}


def discover() -> list[Path]:
    return sorted(p for p in HERE.glob("*.py") if p.stem not in NOT_BENCHMARKS and not p.stem.startswith("_"))


def run_script(path: Path, threads: int, timeout_s: float, args: list[str]) -> dict:
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads),
           "LOCBENCH_BENCH_THREADS": str(threads), "PYTHONUNBUFFERED": "1"}
    start = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, str(path), *args], capture_output=True, text=True, timeout=timeout_s,
                              env=env, cwd=HERE.parent)
    except subprocess.TimeoutExpired:
        return {"status": "timeout", "seconds": time.perf_counter() - start, "limit_s": timeout_s, "args": args}
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        return {"status": "failed", "seconds": seconds, "returncode": proc.returncode,
                "stderr_tail": proc.stderr[-2000:]}
    try:
        figures = json.loads(proc.stdout)
    except json.JSONDecodeError:
        # Tolerate log lines before the JSON document.
        start_at = proc.stdout.find("{")
        try:
            figures = json.loads(proc.stdout[start_at:]) if start_at >= 0 else None
        except json.JSONDecodeError:
            figures = None
        if figures is None:
            return {"status": "failed", "seconds": seconds, "error": "stdout is not one JSON document",
                    "stdout_tail": proc.stdout[-2000:]}
    return {"status": "ok", "seconds": seconds, "args": args, "figures": figures}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "results.json")
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds per script")
    parser.add_argument("--only", default="", help="comma-separated script names (without .py)")
    parser.add_argument("--skip", default="", help="comma-separated script names to leave out")
    args = parser.parse_args()
    only = {s.strip() for s in args.only.split(",") if s.strip()}
    skip = {s.strip() for s in args.skip.split(",") if s.strip()}
    scripts = [p for p in discover() if (not only or p.stem in only) and p.stem not in skip]
    total_start = time.perf_counter()
    results = {}
    for path in scripts:
        print(f"[run_all] {path.name} ...", file=sys.stderr, flush=True)
        results[path.stem] = run_script(path, args.threads, args.timeout, SUITE_ARGS.get(path.stem, []))
        print(f"[run_all] {path.name}: {results[path.stem]['status']} in {results[path.stem]['seconds']:.1f} s",
              file=sys.stderr, flush=True)
    report = {
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "threads": args.threads,
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "total_seconds": time.perf_counter() - total_start,
        "benchmarks": results,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(report, indent=2) + "\n")
    tmp.replace(args.out)
    print(json.dumps(report, indent=2))
    return 0 if all(r["status"] == "ok" for r in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
