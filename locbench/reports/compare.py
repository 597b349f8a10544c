"""The regression gate: compare a CURRENT run against a BASELINE run, method by method, frame by frame.

Refusals first (`compare_runs` raises ResultsError, exit 2): runs on different datasets or
environments always; and, unless `allow_differences` (then each becomes a loud warning in the
verdict), runs that differ in their dataset content fingerprint, run configuration (config.yaml
apart from name, cache and report settings), threads, seeds, map size, query sequences or the
query frames a method localized. A missing fingerprint is a warning. Method configs that differ
(what a pull request may change on purpose) are stated in the verdict.

Then, per method present and successful in both runs, on the frames both localized (paired by
sequence and frame; with several seeds, by seed too), read through `locbench.results`:
- translation and rotation error, mean, median and p95 (over frames both runs localized): the
  difference CURRENT - BASELINE with a paired bootstrap 95 % interval and a Wilcoxon signed-rank p.
  A regression when the interval lies above zero AND the growth exceeds the relative limit
  `max_error_increase` AND the absolute floor (`error_floor_m`, `rotation_floor_deg`); or when the
  whole interval lies above the floor (a shift of every frame, however large the errors are);
- recall at every threshold of the run (failed frames are misses): a regression when the paired
  interval of the difference lies below zero AND the drop exceeds `max_recall_drop` (points);
- place-recognition recall@1 and @1% (from the summaries, not paired): a drop > `max_recall_drop`;
- failed-frame share: paired, a regression when the interval lies above zero AND the growth
  exceeds `max_failure_rate_increase` (points);
- latency per frame: CPU time (`cpu_ms` column) when both runs recorded it, else wall time
  (`latency_ms`); `latency_measure` forces one. A regression when a one-sided Mann-Whitney U test
  says CURRENT is slower (p < `latency_alpha`) AND the ratio of medians exceeds
  1 + `max_latency_increase` AND the medians differ by more than `latency_floor_ms`. The other
  measure is shown beside it, and the calibration workload's speed ratio as information only;
- storage: a regression when it grows by more than `max_storage_increase` AND `storage_floor_bytes`;
- how far the answers moved (median distance between the two runs' estimates): information.
Methods: in the baseline only -> regression ("missing") unless `allow_missing_methods`; in the
current run only -> "new" (information); ok in the baseline but failed now -> regression; failed
in both -> "still failing" (information); failed in the baseline and ok now -> "recovered".
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from locbench.errors import ResultsError
from locbench.results import MethodResult, RunResults, read_frames, stat

PASS, REGRESSION, IMPROVED, INFO = "pass", "regression", "improved", "info"
VERDICT_MARKS = {PASS: "✅ pass", REGRESSION: "❌ regression", IMPROVED: "🟢 improved", INFO: "ℹ️ info"}
COMPARISON_VERSION = 2
LATENCY_MEASURES = ("auto", "cpu", "wall")
# config.yaml keys that do not change what is measured
CONFIG_KEYS_IGNORED = frozenset({"name", "cache_dir", "use_fit_cache", "reports", "methods", "progress"})
_THRESHOLD = re.compile(r"^(?P<m>[0-9.]+)m_(?P<d>[0-9.]+)deg$")


@dataclass
class GateRules:
    """Thresholds of the gate. Relative limits are fractions (0.10 = 10 %), point limits are
    fractions of all frames (0.02 = 2 points)."""

    max_error_increase: float = 0.10
    error_floor_m: float = 0.05
    rotation_floor_deg: float = 0.1
    max_recall_drop: float = 0.02
    max_failure_rate_increase: float = 0.01
    max_latency_increase: float = 0.10
    latency_floor_ms: float = 0.2
    latency_alpha: float = 0.01
    max_storage_increase: float = 0.05
    storage_floor_bytes: float = 4096
    resamples: int = 2000
    seed: int = 0
    latency_measure: str = "auto"
    allow_missing_methods: bool = False
    allow_differences: bool = False

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if isinstance(value, bool) or isinstance(value, str):
                continue
            if not math.isfinite(value) or value < 0:
                raise ResultsError(f"gate rule {name} must be a finite number >= 0, got {value!r}")
        if self.latency_measure not in LATENCY_MEASURES:
            raise ResultsError(f"gate rule latency_measure must be one of {', '.join(LATENCY_MEASURES)}, "
                               f"got {self.latency_measure!r}")
        if not 0 < self.latency_alpha < 1 or self.resamples < 100:
            raise ResultsError("gate rules: latency_alpha must lie in (0, 1) and resamples be >= 100")


def parse_limit(text: str | float, *, option: str = "limit") -> float:
    """A relative limit as a fraction: '10%' -> 0.10 and '0.1x' (0.1 times the baseline) -> 0.10.
    A bare number is ambiguous (is 0.1 ten percent or a tenth of one?) and raises ResultsError."""
    raw = str(text).strip()
    lowered = raw.lower()
    if lowered.endswith("%"):
        number, scale = lowered[:-1].strip(), 0.01
    elif lowered.endswith("x"):
        number, scale = lowered[:-1].strip(), 1.0
    else:
        try:
            float(raw)
        except ValueError:
            raise ResultsError(f"{option}: expected a limit such as '10%' or '0.1x', got {raw!r}") from None
        raise ResultsError(f"{option}: a bare number {raw!r} is ambiguous; write it as a percentage "
                           f"('{raw}%') or as a multiple of the baseline ('{raw}x' = {100 * float(raw):g}%)")
    try:
        value = float(number) * scale
    except ValueError:
        raise ResultsError(f"{option}: expected a limit such as '10%' or '0.1x', got {raw!r}") from None
    if not math.isfinite(value) or value < 0:
        raise ResultsError(f"{option}: a limit must be a finite number >= 0, got {raw!r}")
    return value


def parse_points(text: str | float, *, option: str = "limit") -> float:
    """A limit in percentage points of all frames: '1%' or '1pt' -> 0.01. A bare number raises."""
    raw = str(text).strip().lower()
    for suffix in ("pts", "pt", "%"):
        if raw.endswith(suffix):
            try:
                value = float(raw[: -len(suffix)].strip()) / 100.0
            except ValueError:
                break
            if not math.isfinite(value) or value < 0:
                break
            return value
    raise ResultsError(f"{option}: expected percentage points such as '2%' or '2pt', got {str(text)!r}")


@dataclass
class Check:
    """One metric of one method: baseline vs current, the evidence and the verdict."""

    method: str
    metric: str
    verdict: str
    baseline: float | None = None
    current: float | None = None
    change: float | None = None  # relative (errors, latency, storage) or in points (recall, failures)
    change_kind: str = "relative"  # "relative" | "points" | "absolute"
    ci95: tuple[float, float] | None = None  # interval of the difference (or of the latency ratio)
    p_value: float | None = None
    unit: str = ""
    limit: str = ""
    note: str = ""


@dataclass
class Comparison:
    baseline: str
    current: str
    rules: GateRules
    latency_rule: str
    baseline_sha: str | None = None
    current_sha: str | None = None
    checks: list[Check] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)  # differences the user allowed, stated loudly
    config_differences: list[str] = field(default_factory=list)

    @property
    def regressions(self) -> list[Check]:
        return [c for c in self.checks if c.verdict == REGRESSION]

    @property
    def improvements(self) -> list[Check]:
        return [c for c in self.checks if c.verdict == IMPROVED]

    @property
    def passed(self) -> bool:
        return not self.regressions

    @property
    def exit_code(self) -> int:
        return 0 if self.passed else 1

    def to_dict(self) -> dict[str, Any]:
        return {"comparison_version": COMPARISON_VERSION, "passed": self.passed,
                "regressions": len(self.regressions), "baseline": self.baseline, "current": self.current,
                "baseline_sha": self.baseline_sha, "current_sha": self.current_sha, "rules": asdict(self.rules),
                "latency_rule": self.latency_rule, "notes": self.notes, "warnings": self.warnings,
                "config_differences": self.config_differences,
                "checks": [asdict(c) for c in self.checks]}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2) + "\n"

    def to_markdown(self, **options) -> str:
        from locbench.reports.gate_markdown import render_gate_markdown

        return render_gate_markdown(self, **options)


# ---------------------------------------------------------------------------------------------
# comparability

def _seeds(run: RunResults) -> list[int]:
    seeds = run.manifest.get("seeds")
    if isinstance(seeds, list) and seeds:
        return [int(s) for s in seeds]
    config_seeds = run.raw.get("seeds")
    if isinstance(config_seeds, list) and config_seeds:
        return [int(s) for s in config_seeds]
    seed = run.manifest.get("seed")
    return [int(seed)] if isinstance(seed, (int, float)) and not isinstance(seed, bool) else []


def _fingerprint(run: RunResults) -> str | None:
    value = run.raw.get("dataset_fingerprint") or run.manifest.get("dataset_fingerprint")
    return str(value) if value else None


def _run_config(run: RunResults) -> dict:
    """config.yaml of the run (empty when absent): the settings that shape the measurement."""
    path = run.config_path
    if not path.is_file():
        return {}
    from locbench.config import load_yaml
    from locbench.errors import ConfigError

    try:
        data = load_yaml(path)
    except ConfigError as exc:
        raise ResultsError(f"{path}: unreadable run config ({exc})") from None
    return data if isinstance(data, dict) else {}


def _describe(value: Any) -> str:
    text = json.dumps(value, sort_keys=True, default=str)
    return text if len(text) <= 80 else text[:77] + "..."


def _flat(prefix: str, value: Any) -> dict[str, Any]:
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for key in sorted(value):
            out.update(_flat(f"{prefix}.{key}" if prefix else str(key), value[key]))
        return out
    return {prefix: value}


def config_differences(a: dict, b: dict, *, ignored: frozenset = frozenset()) -> list[str]:
    """'key: A → B' for every (nested) key whose value differs."""
    fa = _flat("", {k: v for k, v in a.items() if k not in ignored})
    fb = _flat("", {k: v for k, v in b.items() if k not in ignored})
    return [f"{key}: {_describe(fa.get(key, '(unset)'))} → {_describe(fb.get(key, '(unset)'))}"
            for key in sorted(set(fa) | set(fb)) if fa.get(key, "(unset)") != fb.get(key, "(unset)")]


def run_differences(baseline: RunResults, current: RunResults) -> tuple[list[str], list[str]]:
    """(refusals, warnings) from comparing the two runs' settings, before any frame is read."""
    refusals: list[str] = []
    warnings: list[str] = []
    if baseline.dataset != current.dataset:
        raise ResultsError(f"cannot compare runs on different datasets: baseline {baseline.path} used "
                           f"{baseline.dataset!r}, current {current.path} used {current.dataset!r}")
    if baseline.environment != current.environment:
        raise ResultsError(f"cannot compare an {baseline.environment} run with an {current.environment} run")
    fb, fc = _fingerprint(baseline), _fingerprint(current)
    if fb and fc and fb != fc:
        refusals.append(f"dataset content fingerprint differs: {fb} vs {fc} (the data changed)")
    elif not (fb and fc):
        missing = " and ".join(n for n, f in (("baseline", fb), ("current", fc)) if not f)
        warnings.append(f"no dataset content fingerprint in the {missing} run: cannot check that both "
                        "runs used the same data")
    for difference in config_differences(_run_config(baseline), _run_config(current),
                                         ignored=CONFIG_KEYS_IGNORED):
        refusals.append(f"run config differs: {difference}")
    tb, tc = baseline.manifest.get("threads"), current.manifest.get("threads")
    if tb is not None and tc is not None and tb != tc:
        refusals.append(f"threads differ: {tb} vs {tc} (latencies are not comparable)")
    sb, sc = _seeds(baseline), _seeds(current)
    if sb and sc and sb != sc:
        refusals.append(f"seeds differ: {sb} vs {sc}")
    if baseline.map_frames != current.map_frames:
        refusals.append(f"map sizes differ: {baseline.map_frames} vs {current.map_frames} frames")
    if set(baseline.sequence_names) != set(current.sequence_names):
        refusals.append(f"query sequences differ: {sorted(baseline.sequence_names)} vs "
                        f"{sorted(current.sequence_names)}")
    return refusals, warnings


# ---------------------------------------------------------------------------------------------
# per-frame data

@dataclass
class MethodFrames:
    """A method's per-frame columns over all its query sequences (and seeds), keyed for pairing."""

    keys: list[tuple[Any, str, int]]  # (seed, sequence, frame)
    ok: np.ndarray  # (K,) bool
    translation_m: np.ndarray  # (K,) NaN where failed
    rotation_deg: np.ndarray
    latency_ms: np.ndarray
    cpu_ms: np.ndarray | None  # None when the CSVs have no cpu_ms column
    position: np.ndarray  # (K, 3) estimated position, NaN where failed

    def subset(self, index: np.ndarray) -> "MethodFrames":
        return MethodFrames([self.keys[i] for i in index], self.ok[index], self.translation_m[index],
                            self.rotation_deg[index], self.latency_ms[index],
                            None if self.cpu_ms is None else self.cpu_ms[index], self.position[index])


def _frames_file(run: RunResults, method: str, sequence: str, seed: int | None):
    if seed is None:
        return run.frames_path(method, sequence)
    try:
        return run.frames_path(method, sequence, seed=seed)
    except TypeError:
        raise ResultsError(f"{run.path}: a run of several seeds, but this locbench's run-folder reader "
                           "has no per-seed frames (frames/<method>/seed-<s>/<sequence>.csv)") from None


def load_method_frames(run: RunResults, method: str) -> MethodFrames:
    """Per-frame columns of one method from its CSVs (via `RunResults.frames_path`/`read_frames`)."""
    seeds = _seeds(run)
    seed_list: list[int | None] = list(seeds) if len(seeds) > 1 else [None]
    keys: list[tuple[Any, str, int]] = []
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("ok", "t", "r", "lat", "cpu", "pos")}
    has_cpu = True
    for seed in seed_list:
        for sequence in run.methods[method].sequences:
            path = _frames_file(run, method, sequence, seed)
            if not path.exists():
                raise ResultsError(f"{path}: per-frame CSV of method {method!r}, sequence {sequence!r} not found")
            columns = read_frames(path)
            n = len(columns.get("frame", []))
            for required in ("frame", "status", "latency_ms"):
                if required not in columns:
                    raise ResultsError(f"{path}: per-frame CSV has no {required!r} column")
            keys += [(seed, sequence, int(f)) for f in columns["frame"]]
            parts["ok"].append(columns["status"] == "ok")
            nan = np.full(n, np.nan)
            parts["t"].append(columns.get("translation_error_m", nan))
            parts["r"].append(columns.get("rotation_error_deg", nan))
            parts["lat"].append(columns["latency_ms"])
            if "cpu_ms" in columns:
                parts["cpu"].append(np.array([_float(v) for v in columns["cpu_ms"]]))
            else:
                has_cpu = False
            parts["pos"].append(np.stack([columns.get(k, nan) for k in ("tx", "ty", "tz")], axis=1))
    cat = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in parts.items()}
    ok = cat["ok"].astype(bool) & np.isfinite(cat["t"]) if len(keys) else np.zeros(0, bool)
    return MethodFrames(keys, ok, cat["t"], cat["r"], cat["lat"], cat["cpu"] if has_cpu and len(keys) else None,
                        cat["pos"].reshape(-1, 3))


def _float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def pair_frames(base: MethodFrames, cur: MethodFrames) -> tuple[MethodFrames, MethodFrames, int, int]:
    """Both runs restricted to their common frames, in the same order; also the counts of frames
    only the baseline / only the current run has."""
    index_c = {k: i for i, k in enumerate(cur.keys)}
    ib = [i for i, k in enumerate(base.keys) if k in index_c]
    ic = [index_c[base.keys[i]] for i in ib]
    return (base.subset(np.array(ib, dtype=int)), cur.subset(np.array(ic, dtype=int)),
            len(base.keys) - len(ib), len(cur.keys) - len(ic))


# ---------------------------------------------------------------------------------------------
# checks

def _relative(base: float, cur: float) -> float | None:
    if base > 0:
        return (cur - base) / base
    return 0.0 if cur == base else math.inf


def _error_check(method: str, metric: str, unit: str, base: np.ndarray, cur: np.ndarray, statistic: str,
                 floor: float, rules: GateRules) -> Check:
    from locbench.stats import paired_comparison

    limit = (f"+{100 * rules.max_error_increase:g}% and +{floor:g} {unit}, significant; "
             f"or the whole interval above +{floor:g} {unit}")
    if base.size == 0:
        return Check(method, metric, INFO, unit=unit, limit=limit, note="no frame localized in both runs")
    pc = paired_comparison(base, cur, statistic, resamples=rules.resamples, seed=rules.seed)
    change = _relative(pc.baseline, pc.current)
    grew = change is not None and change > rules.max_error_increase and pc.difference > floor
    shrank = change is not None and change < -rules.max_error_increase and -pc.difference > floor
    note = ""
    if (grew and pc.significant_increase) or pc.ci95[0] > floor:
        verdict = REGRESSION
        if not grew:
            note = "every frame got worse: the whole interval lies above the floor"
    elif (shrank and pc.significant_decrease) or pc.ci95[1] < -floor:
        verdict = IMPROVED
    else:
        verdict = PASS
        if grew or shrank:
            note = "beyond the limit but inside the noise (the interval contains 0)"
    return Check(method, metric, verdict, pc.baseline, pc.current, change, "relative", pc.ci95, pc.p_value,
                 unit, limit, note)


def _points_check(method: str, metric: str, base: np.ndarray, cur: np.ndarray, limit_points: float,
                  rules: GateRules, *, higher_is_better: bool) -> Check:
    """A share of frames (recall: higher is better; failures: lower is better), paired."""
    from locbench.stats import paired_comparison

    word = "drop" if higher_is_better else "growth"
    limit = f"{word} over {100 * limit_points:g} pts, significant"
    if base.size == 0:
        return Check(method, metric, INFO, unit="%", limit=limit, note="no common frames")
    pc = paired_comparison(base.astype(float), cur.astype(float), "mean", resamples=rules.resamples,
                           seed=rules.seed)
    worse = -pc.difference if higher_is_better else pc.difference
    worse_significant = pc.significant_decrease if higher_is_better else pc.significant_increase
    better_significant = pc.significant_increase if higher_is_better else pc.significant_decrease
    note = ""
    if worse > limit_points and worse_significant:
        verdict = REGRESSION
    elif -worse > limit_points and better_significant:
        verdict = IMPROVED
    else:
        verdict = PASS
        if abs(worse) > limit_points:
            note = "beyond the limit but inside the noise (the interval contains 0)"
    return Check(method, metric, verdict, pc.baseline, pc.current, pc.difference, "points", pc.ci95, pc.p_value,
                 "%", limit, note)


def _recall_thresholds(summary: dict) -> list[tuple[str, float, float]]:
    out = []
    for key in (summary.get("recall") or {}):
        match = _THRESHOLD.match(str(key))
        if match:
            out.append((str(key), float(match["m"]), float(match["d"])))
    return out


def _hits(frames: MethodFrames, metres: float, degrees: float) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return frames.ok & (frames.translation_m <= metres) & (frames.rotation_deg <= degrees)


def latency_check(method: str, measure: str, base: np.ndarray, cur: np.ndarray, rules: GateRules, *,
                   deciding: bool) -> Check:
    from locbench.stats import latency_comparison

    label = "CPU time" if measure == "cpu" else "wall time"
    metric = f"latency p50, {label}"
    limit = (f"+{100 * rules.max_latency_increase:g}% and +{rules.latency_floor_ms:g} ms, "
             f"Mann-Whitney p under {rules.latency_alpha:g}")
    try:
        lc = latency_comparison(base, cur, resamples=rules.resamples, seed=rules.seed)
    except ValueError as exc:
        return Check(method, metric, INFO, unit="ms", limit=limit, note=f"not compared: {exc}")
    change = lc.ratio - 1.0
    diff = lc.current_median - lc.baseline_median
    slower = lc.p_slower < rules.latency_alpha and change > rules.max_latency_increase and diff > rules.latency_floor_ms
    faster = lc.p_faster < rules.latency_alpha and -change > rules.max_latency_increase and -diff > rules.latency_floor_ms
    verdict = REGRESSION if slower else IMPROVED if faster else PASS
    note = ""
    if not deciding:
        note = ("information only: CPU time decides; " if measure == "wall" else "information only; ") + (
            "slower by this measure" if slower else "faster by this measure" if faster else "no significant change")
        verdict = INFO
    elif verdict == PASS and abs(change) > rules.max_latency_increase:
        note = "beyond the limit but not significant"
    return Check(method, metric, verdict, lc.baseline_median, lc.current_median, change, "relative", lc.ci95,
                 min(lc.p_slower, lc.p_faster), "ms", limit, note)


def _storage_check(method: str, base: float | None, cur: float | None, rules: GateRules) -> Check:
    limit = f"+{100 * rules.max_storage_increase:g}% and +{rules.storage_floor_bytes:g} B"
    if base is None or cur is None:
        return Check(method, "storage", INFO, base, cur, unit="B", limit=limit, note="not recorded in both runs")
    change = _relative(base, cur)
    if change > rules.max_storage_increase and cur - base > rules.storage_floor_bytes:
        verdict = REGRESSION
    elif change < -rules.max_storage_increase and base - cur > rules.storage_floor_bytes:
        verdict = IMPROVED
    else:
        verdict = PASS
    return Check(method, "storage", verdict, base, cur, change, "relative", unit="B", limit=limit)


def choose_latency_measure(rules: GateRules, base: MethodFrames, cur: MethodFrames) -> str:
    both_cpu = (base.cpu_ms is not None and cur.cpu_ms is not None
                and np.isfinite(base.cpu_ms).any() and np.isfinite(cur.cpu_ms).any())
    if rules.latency_measure == "cpu":
        if not both_cpu:
            raise ResultsError("--latency-measure cpu: a run has no cpu_ms column in its per-frame CSVs")
        return "cpu"
    if rules.latency_measure == "wall":
        return "wall"
    return "cpu" if both_cpu else "wall"


def _compare_method(name: str, base: MethodResult, cur: MethodResult, base_run: RunResults,
                    cur_run: RunResults, rules: GateRules, refusals: list[str]) -> list[Check]:
    bf_all, cf_all = load_method_frames(base_run, name), load_method_frames(cur_run, name)
    bf, cf, only_base, only_cur = pair_frames(bf_all, cf_all)
    if (only_base or only_cur) and base.status == cur.status == "ok":  # "incomplete" is its own regression
        refusals.append(f"{name}: the runs localized different query frames ({len(bf.keys)} common, "
                        f"{only_base} only in the baseline, {only_cur} only in the current run)")
    checks: list[Check] = []
    both = bf.ok & cf.ok
    for quantity, unit, floor, b_values, c_values in (
            ("translation error", "m", rules.error_floor_m, bf.translation_m, cf.translation_m),
            ("rotation error", "°", rules.rotation_floor_deg, bf.rotation_deg, cf.rotation_deg)):
        for statistic in ("mean", "median", "p95"):
            checks.append(_error_check(name, f"{quantity} {statistic}", unit, b_values[both], c_values[both],
                                       statistic, floor, rules))
    for key, metres, degrees in _recall_thresholds(base.summary):
        checks.append(_points_check(name, f"recall {metres:g} m / {degrees:g}°", _hits(bf, metres, degrees),
                                    _hits(cf, metres, degrees), rules.max_recall_drop, rules, higher_is_better=True))
    for key, label in (("recall@1", "place recognition recall@1"), ("recall@1%", "place recognition recall@1%")):
        b_pr, c_pr = stat(base.summary, "place_recognition", key), stat(cur.summary, "place_recognition", key)
        if b_pr is None and c_pr is None:
            continue
        limit = f"drop over {100 * rules.max_recall_drop:g} pts"
        if b_pr is None or c_pr is None:
            checks.append(Check(name, label, REGRESSION if c_pr is None else INFO, b_pr, c_pr, unit="%", limit=limit,
                                note="not in the current run" if c_pr is None else "new in the current run"))
            continue
        drop = b_pr - c_pr
        verdict = REGRESSION if drop > rules.max_recall_drop else IMPROVED if -drop > rules.max_recall_drop else PASS
        checks.append(Check(name, label, verdict, b_pr, c_pr, c_pr - b_pr, "points", unit="%", limit=limit,
                            note="from the summaries (not paired)"))
    checks.append(_points_check(name, "failed frames", ~bf.ok, ~cf.ok, rules.max_failure_rate_increase, rules,
                                higher_is_better=False))
    measure = choose_latency_measure(rules, bf, cf)
    for option in ("cpu", "wall"):
        samples = (bf.cpu_ms, cf.cpu_ms) if option == "cpu" else (bf.latency_ms, cf.latency_ms)
        if samples[0] is None or samples[1] is None:
            continue
        checks.append(latency_check(name, option, samples[0], samples[1], rules, deciding=option == measure))
    checks.append(_storage_check(name, base.storage_bytes, cur.storage_bytes, rules))
    if both.any():
        moved = np.linalg.norm(cf.position[both] - bf.position[both], axis=1)
        moved = moved[np.isfinite(moved)]
        if moved.size:
            checks.append(Check(name, "answers moved (median)", INFO, None, float(np.median(moved)), unit="m",
                                change_kind="absolute",
                                note=f"distance between the two runs' estimates of a frame; max {moved.max():.3g} m"))
    return checks


def latency_information(baseline: RunResults, current: RunResults) -> str:
    """How latency is judged, plus the calibration workloads' speed ratio (information only)."""
    rule = ("per-frame times compared with a one-sided Mann-Whitney U test plus a minimum effect on the "
            "ratio of medians; CPU time decides when both runs recorded it (other jobs on the machine "
            "do not inflate it), else wall time")
    b, c = baseline.calibration, current.calibration
    if b and c and b.get("workload") == c.get("workload"):
        from locbench.runner.calibration import calibration_seconds

        b_s, c_s = calibration_seconds(b), calibration_seconds(c)
        rule += (f". Calibration workload {b.get('workload')!r}: baseline {b_s * 1000:.1f} ms, current "
                 f"{c_s * 1000:.1f} ms (information only, not used in the verdict)")
    return rule


def _sha(run: RunResults) -> str | None:
    git = run.manifest.get("git") if isinstance(run.manifest.get("git"), dict) else {}
    sha = run.manifest.get("git_sha") or git.get("sha")
    return str(sha) if sha else None


def _refuse(refusals: list[str]) -> None:
    raise ResultsError("the runs are not comparable (pass --allow-differences to compare anyway):\n  - "
                       + "\n  - ".join(refusals))


def compare_runs(baseline: RunResults, current: RunResults, rules: GateRules | None = None) -> Comparison:
    """Compare two loaded runs. Raises ResultsError when they are not comparable (see the module
    docstring), naming every difference."""
    rules = rules or GateRules()
    refusals, warnings = run_differences(baseline, current)
    if refusals and not rules.allow_differences:
        _refuse(refusals)
    comparison = Comparison(str(baseline.path), str(current.path), rules, latency_information(baseline, current),
                            _sha(baseline), _sha(current))
    for name in list(baseline.methods) + [n for n in current.methods if n not in baseline.methods]:
        base, cur = baseline.methods.get(name), current.methods.get(name)
        if cur is None:
            verdict = INFO if rules.allow_missing_methods else REGRESSION
            comparison.checks.append(Check(name, "method", verdict, note="missing from the current run"))
        elif base is None:
            comparison.checks.append(Check(name, "method", INFO, note="new in the current run"))
        elif base.ok and not cur.ok:
            last = (cur.error or "").strip().splitlines()
            comparison.checks.append(Check(name, "method", REGRESSION,
                                           note=f"failed in the current run: {last[-1][:120] if last else ''}"))
        elif not base.ok and not cur.ok:
            comparison.checks.append(Check(name, "method", INFO, note="still failing (failed in both runs)"))
        elif not base.ok:
            comparison.checks.append(Check(name, "method", INFO, note="recovered (failed in the baseline)"))
        else:
            if cur.status == "incomplete" and base.status != "incomplete":
                comparison.checks.append(Check(name, "method", REGRESSION,
                                               note="incomplete in the current run (query sequences missing)"))
            differences = config_differences(base.raw.get("config") or {}, cur.raw.get("config") or {})
            comparison.config_differences += [f"{name}: {d}" for d in differences]
            if base.localizer != cur.localizer:
                comparison.config_differences.append(f"{name}: localizer {base.localizer} → {cur.localizer}")
            comparison.checks.extend(_compare_method(name, base, cur, baseline, current, rules, refusals))
    if refusals and not rules.allow_differences:
        _refuse(refusals)
    comparison.warnings = refusals + warnings
    return comparison
