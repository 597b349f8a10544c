"""How often is the regression gate (`locbench compare`) right on this machine? Prints JSON.

What it does (about 3 minutes of runs on 2 idle cores with the quick town and fits cached, 10+
minutes when other jobs load the machine; judging the pairs adds 2-5 minutes):
1. Real runs, each in its own process (`--in-process`: all in this one), of `scancontext,icp` on the quick town, 40 frames per
   query sequence (4 sequences, 160 frames per method), 1 thread, seed 0, through the wrapper
   plugin `benchmarks/gate_seeded_plugin.py` (`gate-seeded`, registered with
   `load_plugins(extra_plugins=...)`; the built-ins are not edited). Variants:
     baseline  - no change (the wrapper only reports each call's CPU time as `cpu_ms`);
     latency   - icp +25 % per call (CPU spin of a quarter of the inner call's CPU time);
     offset    - every answer of both methods moved 0.1 m;
     recall    - every 20th answer of icp moved 0.3 m: icp's 0.25 m / 2 deg recall drops 5 points.
   The runs are interleaved in time (baseline, latency, offset, recall, baseline, ...), as the
   example CI workflow measures baseline and current in one job.
2. Pairs, each judged by `locbench.reports.compare.compare_runs` with the default rules:
     identical pairs  - every ordered pair of distinct baseline runs (B_i, B_j), i != j (both
                        orders, since the machine's load drifts);
     regression pairs - every (B_i, X_j) of a baseline run and a run of that regression.
   Pairs share runs, so they are not independent draws: with 8 baseline runs and 3 of each
   regression there are 56 identical pairs and 24 pairs of each regression from 17 runs.
   No run folder is rewritten: every regression was measured by a real run of the wrapper.
3. Also (`--interleaved-runs`, 5): runs of `gate-interleaved`, which times the baseline, a second
   baseline and the +25 % variant frame by frame in one process; each query sequence of each run
   is one identical and one latency pair, judged by the gate's latency rule. This is what measuring
   two variants interleaved in one job buys, reported apart (`interleaved_in_one_process`).
4. Reports the false-alarm rate (identical pairs that failed) and each detection rate
   (regression pairs that failed), with the checks that fired. Targets: false alarms <= 5 %,
   detection >= 95 %.

The JSON also gives each run's median CPU and wall time per method (the run-to-run noise) and the
false-alarm and latency-detection rates for other minimum latency effects (`latency_limit_sweep`).

    python benchmarks/gate_quality.py [--baselines 8] [--regressed 3] [--out DIR [--reuse]] [--in-process]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

METHODS = ("scancontext", "icp")
VARIANTS: dict[str, dict[str, dict]] = {
    "baseline": {},
    "latency": {"icp": {"latency_factor": 1.25}},
    "offset": {"scancontext": {"offset_m": 0.1}, "icp": {"offset_m": 0.1}},
    "recall": {"icp": {"miss_every": 20, "miss_offset_m": 0.3}},
}
# Not part of the rates: the CI user's check of the example workflow (`--one-run DIR --variant
# plugin-change`): a plugin change that costs 30 ms more per icp call and moves icp's answers 0.5 m.
EXTRA_VARIANTS: dict[str, dict[str, dict]] = {"plugin-change": {"icp": {"extra_ms": 30.0, "offset_m": 0.5}}}
TARGET_FALSE_ALARM = 0.05
TARGET_DETECTION = 0.95


INTERLEAVED_VARIANTS = {"scancontext": {"a": {}, "b": {}},
                        "icp": {"a": {}, "b": {}, "latency": {"latency_factor": 1.25}}}


def interleaved_config(*, frames: int = 40, threads: int = 1) -> dict:
    """One run timing variants of each method frame by frame in one process (gate-interleaved)."""
    return {"name": "gate-interleaved", "dataset": "synthetic-town", "size": "quick", "seed": 0,
            "threads": threads, "max_query_frames": frames, "reports": False,
            "methods": [{"name": m, "localizer": "gate-interleaved", "config": {"inner": m, "variants": v}}
                        for m, v in INTERLEAVED_VARIANTS.items()]}


def run_config(variant: str, *, frames: int = 40, threads: int = 1) -> dict:
    """The run config of one variant: each method wrapped by gate-seeded under its own name."""
    changes = {**VARIANTS, **EXTRA_VARIANTS}[variant]
    return {"name": f"gate-{variant}", "dataset": "synthetic-town", "size": "quick", "seed": 0,
            "threads": threads, "max_query_frames": frames, "reports": False,
            "methods": [{"name": m, "localizer": "gate-seeded", "config": {"inner": m, **changes.get(m, {})}}
                        for m in METHODS]}


def one_run(out: Path, variant: str, frames: int) -> None:
    """Run one variant (or "interleaved") into `out` (in this process)."""
    from gate_seeded_plugin import PLUGIN

    from locbench.config import build_config
    from locbench.plugins import load_plugins
    from locbench.runner import RunConfig, run_benchmark

    loaded = load_plugins(extra_plugins=[PLUGIN])
    values = interleaved_config(frames=frames) if variant == "interleaved" else run_config(variant, frames=frames)
    config = build_config(RunConfig, values, where=f"gate_quality {variant}")
    run_benchmark(config, registry=loaded.registry, out_dir=out, progress=False, plugins=loaded.plugins)


_LOADED = None


def run_here(out: Path, variant: str, frames: int) -> float:
    """One variant in this process (plugins loaded once); returns its wall seconds."""
    global _LOADED
    from gate_seeded_plugin import PLUGIN

    from locbench.config import build_config
    from locbench.plugins import load_plugins
    from locbench.runner import RunConfig, run_benchmark

    if _LOADED is None:
        _LOADED = load_plugins(extra_plugins=[PLUGIN])
    start = time.perf_counter()
    config = build_config(RunConfig, run_config(variant, frames=frames), where=f"gate_quality {variant}")
    run_benchmark(config, registry=_LOADED.registry, out_dir=out, progress=False, plugins=_LOADED.plugins)
    return time.perf_counter() - start


def spawn_run(out: Path, variant: str, frames: int) -> float:
    """One variant in a fresh process (as CI runs it); returns its wall seconds."""
    start = time.perf_counter()
    subprocess.run([sys.executable, __file__, "--one-run", str(out), "--variant", variant,
                    "--frames", str(frames)], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def judge(baseline: Path, current: Path, rules=None) -> tuple[bool, list[str]]:
    from locbench.reports.compare import compare_runs
    from locbench.results import load_run

    comparison = compare_runs(load_run(baseline), load_run(current), rules)
    return comparison.passed, [f"{c.method}: {c.metric}" for c in comparison.regressions]


def judge_all(pairs: dict[str, list[tuple[Path, Path]]], rules) -> dict:
    """Rates of failed pairs per kind under `rules` (GateRules)."""
    out = {}
    for kind, kind_pairs in pairs.items():
        failed, fired = 0, Counter()
        for base, cur in kind_pairs:
            passed, regressions = judge(base, cur, rules)
            failed += not passed
            fired.update(regressions)
        rate = failed / len(kind_pairs) if kind_pairs else None
        entry = {"pairs": len(kind_pairs), "failed": failed, "checks_fired": dict(fired.most_common())}
        if kind == "identical":
            entry["false_alarm_rate"] = rate
            entry["target_met"] = rate is not None and rate <= TARGET_FALSE_ALARM
        else:
            entry["detection_rate"] = rate
            entry["target_met"] = rate is not None and rate >= TARGET_DETECTION
        out[kind] = entry
    return out


def interleaved_rates(folders: list[Path], rules) -> dict:
    """False alarms and +25 % detection when the variants were timed frame by frame in one process:
    each (run, query sequence) gives one identical pair (icp a/b and scancontext a/b) and one
    latency pair (icp a/latency, scancontext a/b), judged by the gate's own latency rule
    (`locbench.reports.compare.latency_check` on CPU time)."""
    import numpy as np

    from locbench.reports.compare import REGRESSION, latency_check
    from locbench.results import load_run, read_frames

    def cpu(frames: dict, variant: str) -> np.ndarray:
        return np.array([float(v) if v not in ("", None) else np.nan for v in frames[f"cpu_ms@{variant}"]])

    identical = latency = pairs = 0
    for folder in folders:
        run = load_run(folder)
        for sequence in run.sequence_names:
            frames = {m: read_frames(run.frames_path(m, sequence)) for m in INTERLEAVED_VARIANTS}
            same = {m: latency_check(m, "cpu", cpu(f, "a"), cpu(f, "b"), rules, deciding=True).verdict == REGRESSION
                    for m, f in frames.items()}
            slower = latency_check("icp", "cpu", cpu(frames["icp"], "a"), cpu(frames["icp"], "latency"), rules,
                                   deciding=True).verdict == REGRESSION
            pairs += 1
            identical += any(same.values())
            latency += slower or same["scancontext"]
    return {"pairs": pairs, "frames_per_pair": None if not folders else "one query sequence",
            "false_alarm_rate": identical / pairs if pairs else None,
            "latency_detection_rate": latency / pairs if pairs else None}


def latency_spread(folders: list[Path]) -> dict:
    """Median per-frame time of each method in each run (ms), CPU and wall: the run-to-run noise."""
    import numpy as np

    from locbench.reports.compare import load_method_frames
    from locbench.results import load_run

    out: dict = {}
    for folder in folders:
        run = load_run(folder)
        for method in METHODS:
            frames = load_method_frames(run, method)
            entry = out.setdefault(method, {"cpu_p50_ms": [], "wall_p50_ms": []})
            entry["cpu_p50_ms"].append(round(float(np.nanmedian(frames.cpu_ms)), 3))
            entry["wall_p50_ms"].append(round(float(np.nanmedian(frames.latency_ms)), 3))
    for entry in out.values():
        for key in ("cpu_p50_ms", "wall_p50_ms"):
            entry[key.replace("_ms", "_max_over_min")] = round(max(entry[key]) / min(entry[key]), 3)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baselines", type=int, default=8)
    parser.add_argument("--regressed", type=int, default=3, help="runs of each regression")
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--interleaved-runs", type=int, default=5,
                        help="runs timing the variants frame by frame in one process (0: none)")
    parser.add_argument("--in-process", action="store_true",
                        help="all runs in this process (faster; default: each run in a fresh process, as CI runs it)")
    parser.add_argument("--out", type=Path, default=None, help="keep the run folders here")
    parser.add_argument("--reuse", action="store_true", help="judge the run folders already in --out")
    parser.add_argument("--one-run", type=Path, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--variant", default="baseline", choices=sorted({**VARIANTS, **EXTRA_VARIANTS, "interleaved": 0}),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one_run is not None:
        one_run(args.one_run, args.variant, args.frames)
        return 0

    from locbench.reports.compare import GateRules

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    root = args.out or Path(tempfile.mkdtemp(prefix="gate-quality-"))
    root.mkdir(parents=True, exist_ok=True)
    counts = {"baseline": args.baselines, **{v: args.regressed for v in VARIANTS if v != "baseline"}}
    schedule = [(v, i) for i in range(max(counts.values())) for v in VARIANTS if i < counts[v]]
    runs: dict[str, list[Path]] = {v: [] for v in VARIANTS}
    start = time.perf_counter()
    for variant, i in schedule:
        folder = root / f"{variant}-{i}"
        if not (args.reuse and (folder / "results.json").is_file()):
            shutil.rmtree(folder, ignore_errors=True)
            (run_here if args.in_process else spawn_run)(folder, variant, args.frames)
        runs[variant].append(folder)
    interleaved = []
    for i in range(args.interleaved_runs):
        folder = root / f"interleaved-{i}"
        if not (args.reuse and (folder / "results.json").is_file()):
            shutil.rmtree(folder, ignore_errors=True)
            (run_here if args.in_process else spawn_run)(folder, "interleaved", args.frames)
        interleaved.append(folder)
    run_seconds = time.perf_counter() - start

    # both orders: the machine's load drifts, so (earlier, later) alone would test one direction only
    pairs = {"identical": list(itertools.permutations(runs["baseline"], 2))}
    pairs.update({v: list(itertools.product(runs["baseline"], runs[v])) for v in VARIANTS if v != "baseline"})
    defaults = GateRules()
    report: dict = {"benchmark": "gate_quality", "methods": list(METHODS), "frames_per_sequence": args.frames,
                    "runs": {v: len(p) for v, p in runs.items()}, "in_process": args.in_process,
                    "run_seconds_total": round(run_seconds, 1), "load_average": os.getloadavg(),
                    "latency_spread": latency_spread(runs["baseline"] + runs["latency"]),
                    "default_rules": judge_all(pairs, defaults)}
    sweep = {}
    for limit in (0.05, 0.10, 0.15, 0.20):
        rules = GateRules(max_latency_increase=limit)
        rates = judge_all({k: pairs[k] for k in ("identical", "latency")}, rules)
        sweep[f"{100 * limit:g}%"] = {"false_alarm_rate": rates["identical"]["false_alarm_rate"],
                                      "latency_detection_rate": rates["latency"]["detection_rate"]}
    report["latency_limit_sweep"] = sweep
    if interleaved:
        report["interleaved_in_one_process"] = interleaved_rates(interleaved, defaults)
    report["all_targets_met"] = all(e["target_met"] for e in report["default_rules"].values())
    report["seconds_total"] = round(time.perf_counter() - start, 1)
    if args.out is None:
        shutil.rmtree(root, ignore_errors=True)
    else:
        report["run_folders"] = str(root)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
