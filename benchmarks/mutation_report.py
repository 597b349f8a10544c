"""Mutation score of the modules whose bugs change published numbers; prints JSON.

    python benchmarks/mutation_report.py                 # run mutmut on every target, then report
    python benchmarks/mutation_report.py --module metrics --max-children 2
    python benchmarks/mutation_report.py --read-only     # report the last run's results (mutants/)
    python benchmarks/mutation_report.py --fresh         # forget mutmut's cached results first

mutmut (configured in pyproject.toml, [tool.mutmut]) copies the sources into mutants/, mutates one
function at a time and runs only the tests that cover that function (from its own coverage pass
over the fast test files listed in pytest_add_cli_args_test_selection). This script runs it per
target module, timing each run, then reads mutants/*.meta and prints, per module: mutants, killed,
survived, the score (killed / (killed + survived + no tests)) against the 85 % target, the score
with the equivalent mutants left out, and every surviving mutant with its diff and, where it is
equivalent (no test can kill it), why. Exit status 1 when a module misses the target or a
survivor is unexplained.

Targets: TARGETS below (module, the functions that count, the tests that kill them). To add a
module (the compare gate in locbench/reports/compare.py, the fit-cache key in the runner), add it
to [tool.mutmut] only_mutate, its fast test files to pytest_add_cli_args_test_selection, and an
entry here. Not part of the default CI run: it takes minutes (see the timings it prints). mutmut
keeps its results in mutants/ and re-tests what a change of sources or tests affects; do not edit
the tests while it runs (a later module's run would reset an earlier one's results).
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
        "functions": ["x__as_matrix", "x_rotation_problem", "x_pose_problem", "xǁPoseǁ*"],
        "what": "SE(3) validity checks and Pose",
    },
    "geometry": {
        "file": "locbench/geometry.py",
        "functions": ["x_quaternion_to_rotation", "x_rotation_to_quaternion", "x_quaternion_log",
                      "x_quaternion_exp", "x_euler_to_rotation", "x_xyzrpy_to_matrix"],
        "what": "quaternion helpers, Euler / xyzrpy (Oxford INS and extrinsics, NCLT ground truth and extrinsics)",
    },
    "datasets.splits": {
        "file": "locbench/datasets/splits.py",
        "functions": ["x_*"],
        "what": "split overrides (--map/--val/--query/--query-every)",
    },
}

# Surviving mutants that no test can kill: mutant name -> (text its mutated line contains, why).
# The text is checked against the mutant's diff, so an explanation goes stale (and the mutant is
# listed as unexplained) when an edit of the module renumbers its mutants.
_DTYPE = ("dtype conversion dropped: equivalent for the float64 (bool) arrays the runner passes; "
          "every later numpy operation promotes the same way")
_RESHAPE = "numpy reads any negative size in reshape as 'infer': reshape(-2, k) == reshape(-1, k)"
_SLICE_TRACE = ("a 4x3 or 3x4 slice has the same three diagonal entries and the same [0..2, 0..2] "
                "block as the 3x3 one, and only those are read")
_SHEPPERD = ("the branch taken divides by the largest of 4w^2, 4x^2, 4y^2, 4z^2, which sum to 4, so "
             "the value under the square root is >= 1 and max(value, 1.0) == max(value, 0.0)")
EQUIVALENT: dict[str, tuple[str, str]] = {
    **{f"locbench.metrics.x_{name}": (snippet, _DTYPE) for name, snippet in [
        ("_stack__mutmut_3", "dtype=None"), ("_stack__mutmut_5", "np.asarray(poses, )"),
        ("error_stats__mutmut_3", "dtype=None"), ("error_stats__mutmut_5", "np.asarray(values, )"),
        ("recall_at_thresholds__mutmut_3", "dtype=None"), ("recall_at_thresholds__mutmut_5", "(succeeded, )"),
        ("recall_at_thresholds__mutmut_14", "dtype=None"), ("recall_at_thresholds__mutmut_16", "(translation_m, )"),
        ("recall_at_thresholds__mutmut_25", "dtype=None"), ("recall_at_thresholds__mutmut_27", "(rotation_deg, )"),
        ("latency_stats__mutmut_3", "dtype=None"), ("latency_stats__mutmut_5", "(latencies_ms, )"),
        ("place_recognition_recall__mutmut_7", "dtype=None"),
        ("place_recognition_recall__mutmut_9", "(query_positions, )"),
        ("place_recognition_recall__mutmut_19", "dtype=None"),
        ("place_recognition_recall__mutmut_21", "(map_positions, )"),
        ("place_recognition_recall__mutmut_73", "dtype=None"), ("place_recognition_recall__mutmut_75", "(cands, )"),
        ("umeyama_alignment__mutmut_4", "dtype=None"), ("umeyama_alignment__mutmut_6", "(source, )"),
        ("umeyama_alignment__mutmut_9", "dtype=None"), ("umeyama_alignment__mutmut_11", "(target, )"),
        ("sequence_stats__mutmut_3", "dtype=None"), ("sequence_stats__mutmut_5", "(succeeded, )"),
    ]},
    **{f"locbench.metrics.x_{name}": ("reshape(-2", _RESHAPE) for name in [
        "quaternions__mutmut_11", "place_recognition_recall__mutmut_11", "place_recognition_recall__mutmut_23",
        "place_recognition_recall__mutmut_77"]},
    "locbench.metrics.x_quaternions__mutmut_7": ("m[:4, :3]", _SLICE_TRACE),
    "locbench.metrics.x_quaternions__mutmut_8": ("m[:3, :4]", _SLICE_TRACE),
    "locbench.metrics.x_relative_pose_error__mutmut_58": ("err[:4, :3]", _SLICE_TRACE),
    "locbench.metrics.x_relative_pose_error__mutmut_59": ("err[:3, :4]", _SLICE_TRACE),
    "locbench.metrics.x_relative_pose_error__mutmut_13": (
        "g[:, :4, 3]", "the extra row is the homogeneous 1, whose frame-to-frame difference is 0"),
    "locbench.metrics.x_umeyama_alignment__mutmut_34": (
        "y + my", "cov = yc^T xc and the centred xc sums to zero, so adding 2 my to every row of yc adds "
                  "2 my (sum xc)^T = 0"),
    "locbench.metrics.x_umeyama_alignment__mutmut_42": (
        "np.linalg.det(u) / np.linalg.det(vt)", "both determinants are +-1: the quotient has the product's sign"),
    "locbench.metrics.x_umeyama_alignment__mutmut_45": (
        "<= 0", "the determinant of an orthogonal matrix is +-1, never 0"),
    "locbench.metrics.x_sequence_stats__mutmut_10": (
        "np.full(k, None)", "the object array's failed rows stay None, which the float64 conversions "
                            "downstream turn into the same NaN; succeeded rows get the same floats"),
    "locbench.metrics.x_sequence_stats__mutmut_15": (
        "np.full(k, None)", "as for t_err: None becomes NaN in the float64 conversions downstream"),
    # types.py
    **{f"locbench.{'geometry' if name.startswith(('quaternion', 'rotation_to')) else 'types'}.x_{name}":
       (snippet, _DTYPE) for name, snippet in [
        ("rotation_problem__mutmut_3", "dtype=None"), ("rotation_problem__mutmut_5", "(rotation, )"),
        ("pose_problem__mutmut_3", "dtype=None"), ("pose_problem__mutmut_5", "(matrix, )"),
        ("quaternion_to_rotation__mutmut_3", "dtype=None"), ("quaternion_to_rotation__mutmut_5", "(q_wxyz, )"),
        ("rotation_to_quaternion__mutmut_3", "dtype=None"), ("rotation_to_quaternion__mutmut_5", "(rotation, )"),
        ("quaternion_log__mutmut_3", "dtype=None"), ("quaternion_log__mutmut_5", "(q_wxyz, )"),
        ("quaternion_exp__mutmut_3", "dtype=None"), ("quaternion_exp__mutmut_5", "(log_q, )"),
    ]},
    "locbench.types.xǁPoseǁfrom_rotation_translation__mutmut_12": (
        "dtype=None", "the translation is written into a float64 matrix either way"),
    "locbench.types.xǁPoseǁfrom_rotation_translation__mutmut_14": (
        "(translation, )", "the translation is written into a float64 matrix either way"),
    **{f"locbench.geometry.x_rotation_to_quaternion__mutmut_{n}": (", 1.0)) * 2", _SHEPPERD)
       for n in (29, 71, 113, 153)},
    "locbench.geometry.x_rotation_to_quaternion__mutmut_184": (
        "q[0] > 0", "differs only at w == 0 (a half turn), where q and -q are both on the w >= 0 hemisphere"),
    "locbench.types.x_rotation_problem__mutmut_31": (
        "range(4) for j in range(i, 3)", "for i = 3 the inner range(3, 3) is empty: the same pairs"),
    "locbench.types.x_rotation_problem__mutmut_34": (
        "for j in range(3))", "R^T R - I is symmetric: the lower triangle repeats the upper one"),
    "locbench.types.x_rotation_problem__mutmut_53": (
        "<= 0", "det R == 0 cannot pass the orthonormality check just above"),
    "locbench.geometry.x_quaternion_log__mutmut_10": (
        "q[0] <= 0", "differs only at w == 0, where q and -q are both on the w >= 0 hemisphere (the same "
                     "half turn; the log flips sign, as the convention allows)"),
    "locbench.geometry.x_quaternion_log__mutmut_18": (
        "v_norm <= 1e-12", "at |v| == 1e-12 exactly the log is 0 instead of a 1e-12-long vector"),
    **{f"locbench.geometry.x_quaternion_log__mutmut_{n}": (snippet, "w is in [0, 1] after normalising and the "
                                                       "flip to w >= 0: the lower clip never acts")
       for n, snippet in ((26, "None, 1.0"), (33, "-2.0, 1.0"))},
    **{f"locbench.geometry.x_quaternion_log__mutmut_{n}": (snippet, "rounding guard: a normalised w never "
                                                       "exceeded 1 in 200,000 near-identity trials")
       for n, snippet in ((27, "-1.0, None"), (34, "-1.0, 2.0"))},
    "locbench.geometry.x_quaternion_exp__mutmut_15": (
        "angle <= 1e-12", "at |u| == 1e-12 exactly the answer is [1, 0, 0, 0] instead of one 1e-24 away"),
    "locbench.geometry.x_quaternion_exp__mutmut_31": (
        "q[0] > 0", "cos(|u|) is never exactly 0 in floating point (cos(pi/2) = 6e-17)"),
}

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
    diffs = {k: diff_of(k) for k in survivors} if with_diffs else {}
    explained = {k: EQUIVALENT[k][1] for k in survivors
                 if k in EQUIVALENT and (not with_diffs or EQUIVALENT[k][0] in diffs[k])}
    equivalent = list(explained)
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
        "meets_target": score is not None and score >= TARGET_SCORE,
        **({"run": run} if run else {}),
        "unexplained_survivors": len(survivors) - len(equivalent),
        "survivors": [{"mutant": k, "status": status[k], "equivalent": explained.get(k),
                       **({"diff": diffs[k]} if with_diffs else {})} for k in survivors],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--module", action="append", choices=sorted(TARGETS),
                        help="only this target (repeatable); default: all")
    parser.add_argument("--read-only", action="store_true", help="report the results in mutants/ without running")
    parser.add_argument("--fresh", action="store_true", help="delete mutants/ (mutmut's cache) before running")
    parser.add_argument("--max-children", type=int, default=1, help="parallel mutmut workers (2 shared cores: 1)")
    parser.add_argument("--no-diffs", action="store_true",
                        help="leave the survivors' diffs out (and trust the equivalent list without checking it)")
    args = parser.parse_args(argv)
    names = args.module or list(TARGETS)
    if args.fresh and not args.read_only:
        shutil.rmtree(ROOT / "mutants", ignore_errors=True)
    out: dict = {"tool": "mutmut", "target_score": TARGET_SCORE, "modules": {}}
    for name in names:
        run = None if args.read_only else run_module(TARGETS[name], args.max_children)
        out["modules"][name] = report_module(name, TARGETS[name], run, with_diffs=not args.no_diffs)
    out["all_meet_target"] = all(m["meets_target"] for m in out["modules"].values())
    out["all_survivors_explained"] = all(m["unexplained_survivors"] == 0 for m in out["modules"].values())
    print(json.dumps(out, indent=2, ensure_ascii=False))
    return 0 if out["all_meet_target"] and out["all_survivors_explained"] else 1


if __name__ == "__main__":
    sys.exit(main())
