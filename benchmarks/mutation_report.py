"""Mutation score of the modules whose bugs change published numbers; prints JSON.

    python benchmarks/mutation_report.py                 # run mutmut on every target, then report
    python benchmarks/mutation_report.py --module metrics --max-children 2
    python benchmarks/mutation_report.py --read-only     # report the last run's results (mutants/)

mutmut (configured in pyproject.toml, [tool.mutmut]) copies the sources into mutants/, mutates one
function at a time and runs only the tests that cover that function (from its own coverage pass
over the fast test files listed in pytest_add_cli_args_test_selection). This script runs it per
target module, timing each run, then reads mutants/*.meta and prints, per module: mutants, killed,
survived, the score (killed / (killed + survived + no tests)) against the 85 % target, and every
surviving mutant with its diff and, where it is equivalent (no test can kill it), why.

Targets: TARGETS below (module, the functions that count, the tests that kill them). To add a
module (the compare gate in locbench/reports/compare.py, the fit-cache key in the runner), add it
to [tool.mutmut] only_mutate, its fast test files to pytest_add_cli_args_test_selection, and an
entry here. Not part of the default CI run: it takes minutes (see the timings it prints).
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_SCORE = 0.85

# module name -> source file, mangled function globs (mutmut names a method "xǁClassǁname"),
# and what it is.
TARGETS: dict[str, dict] = {
    "metrics": {
        "file": "locbench/metrics.py",
        "functions": ["x_*"],
        "what": "errors, statistics, recall, latency, place recognition, RPE, Umeyama",
    },
    "types.se3": {
        "file": "locbench/types.py",
        "functions": ["x__as_matrix", "x_rotation_problem", "x_pose_problem", "x_quaternion_to_rotation",
                      "x_rotation_to_quaternion", "x_quaternion_log", "x_quaternion_exp", "xǁPoseǁ*"],
        "what": "SE(3) / quaternion helpers and Pose",
    },
    "datasets.common.euler": {
        "file": "locbench/datasets/common.py",
        "functions": ["x_euler_to_rotation", "x_xyzrpy_to_matrix"],
        "what": "Euler / xyzrpy (Oxford INS and extrinsics, NCLT ground truth and extrinsics)",
    },
    "datasets.splits": {
        "file": "locbench/datasets/splits.py",
        "functions": ["x_*"],
        "what": "split overrides (--map/--val/--query/--query-every)",
    },
}

# Surviving mutants that no test can kill, with why. Keyed by mutmut's mutant name.
EQUIVALENT: dict[str, str] = {}

DETECTED = {"killed", "timeout", "segfault", "caught by type check"}
UNDETECTED = {"survived", "no tests"}


def mutant_module_prefix(source_file: str) -> str:
    return source_file[: -len(".py")].replace("/", ".") + "."


def mutant_function(name: str, prefix: str) -> str:
    return name[len(prefix):].partition("__mutmut_")[0]


def in_target(name: str, target: dict) -> bool:
    prefix = mutant_module_prefix(target["file"])
    return name.startswith(prefix) and any(fnmatch.fnmatchcase(mutant_function(name, prefix), pattern)
                                           for pattern in target["functions"])


def mutmut_command() -> list[str]:
    exe = shutil.which("mutmut", path=str(Path(sys.executable).parent)) or shutil.which("mutmut")
    return [exe] if exe else [sys.executable, "-m", "mutmut"]


def run_module(target: dict, max_children: int) -> dict:
    """mutmut run on the target's functions; returns seconds and the exit status."""
    prefix = mutant_module_prefix(target["file"])
    patterns = [f"{prefix}{pattern}__mutmut_*" for pattern in target["functions"]]
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)  # mutmut puts mutants/ first; the worktree must not shadow it
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("LOCBENCH_CACHE_DIR", str(ROOT / "mutants" / ".cache"))
    start = time.perf_counter()
    done = subprocess.run([*mutmut_command(), "run", "--max-children", str(max_children), *patterns],
                          cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return {"seconds": round(time.perf_counter() - start, 1), "exit_status": done.returncode,
            **({"stderr_tail": done.stderr[-2000:]} if done.returncode else {})}


def read_results(source_file: str) -> dict[str, int | None]:
    meta = ROOT / "mutants" / (source_file + ".meta")
    if not meta.exists():
        return {}
    return json.loads(meta.read_text())["exit_code_by_key"]


def diff_of(name: str) -> str:
    done = subprocess.run([*mutmut_command(), "show", name], cwd=ROOT, capture_output=True, text=True,
                          env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    lines = [line for line in done.stdout.splitlines() if line[:1] in "+-" and line[:3] not in ("+++", "---")]
    return "\n".join(lines)


def report_module(name: str, target: dict, run: dict | None, with_diffs: bool) -> dict:
    from mutmut.stats import status_by_exit_code

    codes = {k: v for k, v in read_results(target["file"]).items() if in_target(k, target)}
    status = {k: status_by_exit_code[v] for k, v in codes.items()}
    counts: dict[str, int] = {}
    for s in status.values():
        counts[s] = counts.get(s, 0) + 1
    detected = sum(n for s, n in counts.items() if s in DETECTED)
    undetected = sum(n for s, n in counts.items() if s in UNDETECTED)
    survivors = sorted(k for k, s in status.items() if s in UNDETECTED)
    equivalent = [k for k in survivors if k in EQUIVALENT]
    score = detected / (detected + undetected) if detected + undetected else None
    score_without_equivalent = (detected / (detected + undetected - len(equivalent))
                                if detected + undetected - len(equivalent) else None)
    return {
        "file": target["file"],
        "what": target["what"],
        "mutants": len(codes),
        "counts": counts,
        "score": None if score is None else round(score, 4),
        "score_excluding_equivalent": None if score_without_equivalent is None else round(score_without_equivalent, 4),
        "meets_target": score is not None and score_without_equivalent >= TARGET_SCORE,
        **({"run": run} if run else {}),
        "survivors": [{"mutant": k, "status": status[k],
                       "equivalent": EQUIVALENT.get(k),
                       **({"diff": diff_of(k)} if with_diffs else {})} for k in survivors],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--module", action="append", choices=sorted(TARGETS),
                        help="only this target (repeatable); default: all")
    parser.add_argument("--read-only", action="store_true", help="report the results in mutants/ without running")
    parser.add_argument("--max-children", type=int, default=1, help="parallel mutmut workers (2 shared cores: 1)")
    parser.add_argument("--no-diffs", action="store_true", help="leave the survivors' diffs out")
    args = parser.parse_args(argv)
    names = args.module or list(TARGETS)
    out: dict = {"tool": "mutmut", "target_score": TARGET_SCORE, "modules": {}}
    for name in names:
        run = None if args.read_only else run_module(TARGETS[name], args.max_children)
        out["modules"][name] = report_module(name, TARGETS[name], run, with_diffs=not args.no_diffs)
    out["all_meet_target"] = all(m["meets_target"] for m in out["modules"].values())
    print(json.dumps(out, indent=2, ensure_ascii=False))
    return 0 if out["all_meet_target"] else 1


if __name__ == "__main__":
    sys.exit(main())
