"""The regression gate: compare a CURRENT run against a BASELINE run, method by method.

Checks per method present and successful in both runs (summary statistics of all query frames):
- translation and rotation error (the run's statistic: mean outdoors, median indoors): a
  regression when it grows by more than `max_error_increase` (relative) AND by more than an
  absolute floor (`error_floor_m`, `rotation_floor_deg`), so 0.010 m -> 0.012 m does not trip;
- failure rate (failed / query frames): a regression when it grows by more than
  `max_failure_rate_increase` (absolute fraction), since errors are over localized frames only;
- median latency (p50): when both manifests recorded the same calibration workload, the current
  median is first rescaled by baseline_calibration / current_calibration (machine-speed
  normalisation); otherwise raw medians are compared and the report says so. A regression when
  it grows by more than `max_latency_increase` AND by more than `latency_floor_ms`;
- storage: a regression when it grows by more than `max_storage_increase` AND by more than
  `storage_floor_bytes`.
Methods: in the baseline only -> regression ("missing") unless `allow_missing_methods`; in the
current run only -> "new" (information); ok in the baseline but failed now -> regression; failed
in both -> "still failing" (not caused by the change, reported, not failing the gate); failed in
the baseline and ok now -> "recovered".
Bad input (unreadable runs, different datasets or environments) raises ResultsError.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

from locbench.errors import ResultsError
from locbench.reports.runfolder import MethodResult, RunResults, stat

PASS, REGRESSION, IMPROVED, INFO = "pass", "regression", "improved", "info"
VERDICT_MARKS = {PASS: "✅ pass", REGRESSION: "❌ regression", IMPROVED: "🟢 improved", INFO: "ℹ️ info"}


@dataclass
class GateRules:
    """Thresholds of the gate; relative limits are fractions (0.10 = 10 %)."""

    max_error_increase: float = 0.10
    max_latency_increase: float = 0.25
    max_storage_increase: float = 0.05
    error_floor_m: float = 0.05
    rotation_floor_deg: float = 0.1
    latency_floor_ms: float = 0.5
    storage_floor_bytes: float = 4096
    max_failure_rate_increase: float = 0.01
    allow_missing_methods: bool = False

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if name != "allow_missing_methods" and (not math.isfinite(value) or value < 0):
                raise ResultsError(f"gate rule {name} must be a finite number >= 0, got {value!r}")


def parse_percent(text: str | float, *, option: str = "limit") -> float:
    """'10%' or '10' -> 0.10 (a bare number is a percentage). Raises ResultsError when invalid."""
    raw = str(text).strip()
    number = raw[:-1].strip() if raw.endswith("%") else raw
    try:
        value = float(number) / 100.0
    except ValueError:
        raise ResultsError(f"{option}: expected a percentage such as '10%', got {raw!r}") from None
    if not math.isfinite(value) or value < 0:
        raise ResultsError(f"{option}: a percentage must be >= 0, got {raw!r}")
    return value


@dataclass
class Check:
    """One metric of one method: baseline vs current and the verdict."""

    method: str
    metric: str
    verdict: str
    baseline: float | None = None
    current: float | None = None
    compared: float | None = None  # the current value the rule used (e.g. rescaled latency)
    change: float | None = None  # relative change of `compared` against `baseline`
    limit: str = ""
    note: str = ""


@dataclass
class Comparison:
    baseline: str
    current: str
    rules: GateRules
    latency_rule: str
    checks: list[Check] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def regressions(self) -> list[Check]:
        return [c for c in self.checks if c.verdict == REGRESSION]

    @property
    def passed(self) -> bool:
        return not self.regressions

    @property
    def exit_code(self) -> int:
        return 0 if self.passed else 1

    def to_dict(self) -> dict[str, Any]:
        return {"comparison_version": 1, "passed": self.passed, "regressions": len(self.regressions),
                "baseline": self.baseline, "current": self.current, "rules": asdict(self.rules),
                "latency_rule": self.latency_rule, "notes": self.notes,
                "checks": [asdict(c) for c in self.checks]}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2) + "\n"

    def to_markdown(self) -> str:
        return render_markdown(self)


def _lower_is_better(method: str, metric: str, base: float | None, cur: float | None, *,
                     limit: float, floor: float, unit: str, compared: float | None = None) -> Check:
    """Verdict for a metric that must not grow: relative limit AND absolute floor."""
    compared = cur if compared is None else compared
    limit_text = f"+{100 * limit:.0f}% and +{floor:g} {unit}"
    if base is None and compared is None:
        return Check(method, metric, INFO, base, cur, compared, None, limit_text, "no value in either run")
    if compared is None:
        return Check(method, metric, REGRESSION, base, cur, None, None, limit_text,
                     "no value in the current run (no frame succeeded?)")
    if base is None:
        return Check(method, metric, INFO, base, cur, compared, None, limit_text, "no baseline value")
    increase = compared - base
    change = increase / base if base > 0 else (0.0 if increase == 0 else math.inf)
    if change > limit and increase > floor:
        verdict = REGRESSION
    elif change < -limit and -increase > floor:
        verdict = IMPROVED
    else:
        verdict = PASS
    return Check(method, metric, verdict, base, cur, compared, change, limit_text)


def _failure_rate(stats: dict) -> float | None:
    frames, failed = stat(stats, "frames"), stat(stats, "failed_frames")
    if not frames:
        return None
    return (failed or 0.0) / frames


def latency_scale(baseline: RunResults, current: RunResults) -> tuple[float | None, str]:
    """Factor that turns the current run's latencies into baseline-machine terms, and the rule."""
    b, c = baseline.calibration, current.calibration
    if b and c and b.get("workload") == c.get("workload"):
        from locbench.runner.calibration import calibration_seconds

        b_s, c_s = calibration_seconds(b), calibration_seconds(c)
        factor = b_s / c_s
        rule = (f"median latency normalised by the calibration workload {b.get('workload')!r} "
                f"(baseline {b_s * 1000:.1f} ms, current {c_s * 1000:.1f} ms): current medians x {factor:.3f}")
        if not 0.5 <= factor <= 2.0:
            rule += (" - the machines' speeds differ by more than 2x, so treat latency verdicts as "
                     "approximate")
        return factor, rule
    if b and c:
        why = (f"the runs timed different calibration workloads ({b.get('workload')!r} vs "
               f"{c.get('workload')!r})")
    else:
        missing = [n for n, cal in (("baseline", b), ("current", c)) if not cal]
        why = f"no calibration recorded in the {' and '.join(missing)} run"
    return None, f"raw median latency ({why}); on a shared machine expect noise"


def _compare_method(name: str, base: MethodResult, cur: MethodResult, rules: GateRules,
                    scale: float | None, statistic: str) -> list[Check]:
    bs, cs = base.summary, cur.summary
    checks = [
        _lower_is_better(name, f"translation error ({statistic}, m)",
                         stat(bs, "translation_error_m", statistic), stat(cs, "translation_error_m", statistic),
                         limit=rules.max_error_increase, floor=rules.error_floor_m, unit="m"),
        _lower_is_better(name, f"rotation error ({statistic}, °)",
                         stat(bs, "rotation_error_deg", statistic), stat(cs, "rotation_error_deg", statistic),
                         limit=rules.max_error_increase, floor=rules.rotation_floor_deg, unit="°"),
    ]
    b_rate, c_rate = _failure_rate(bs), _failure_rate(cs)
    if b_rate is not None and c_rate is not None:
        increase = c_rate - b_rate
        verdict = REGRESSION if increase > rules.max_failure_rate_increase else (
            IMPROVED if -increase > rules.max_failure_rate_increase else PASS)
        checks.append(Check(name, "failure rate", verdict, b_rate, c_rate, c_rate, increase,
                            f"+{100 * rules.max_failure_rate_increase:g} pts"))
    b_lat, c_lat = stat(bs, "latency_ms", "p50"), stat(cs, "latency_ms", "p50")
    compared = c_lat * scale if (c_lat is not None and scale is not None) else c_lat
    latency = _lower_is_better(name, "latency p50 (ms)", b_lat, c_lat, limit=rules.max_latency_increase,
                               floor=rules.latency_floor_ms, unit="ms", compared=compared)
    if scale is not None and compared is not None:
        latency.note = f"current rescaled x {scale:.3f} by calibration"
    checks.append(latency)
    checks.append(_lower_is_better(name, "storage (bytes)", base.storage_bytes, cur.storage_bytes,
                                   limit=rules.max_storage_increase, floor=rules.storage_floor_bytes,
                                   unit="B"))
    b_frames, c_frames = stat(bs, "frames"), stat(cs, "frames")
    if b_frames != c_frames:
        checks.append(Check(name, "query frames", INFO, b_frames, c_frames, note="the runs localized "
                            "different numbers of frames; figures may not be comparable"))
    return checks


def compare_runs(baseline: RunResults, current: RunResults, rules: GateRules | None = None) -> Comparison:
    """Compare two loaded runs; raises ResultsError when they are not comparable at all."""
    rules = rules or GateRules()
    if baseline.dataset != current.dataset:
        raise ResultsError(f"cannot compare runs on different datasets: baseline {baseline.path} used "
                           f"{baseline.dataset!r}, current {current.path} used {current.dataset!r}")
    if baseline.environment != current.environment:
        raise ResultsError(f"cannot compare an {baseline.environment} run with an {current.environment} run")
    scale, latency_rule = latency_scale(baseline, current)
    comparison = Comparison(str(baseline.path), str(current.path), rules, latency_rule)
    if baseline.map_frames != current.map_frames:
        comparison.notes.append(f"map sizes differ: {baseline.map_frames} vs {current.map_frames} frames")
    if set(baseline.sequence_names) != set(current.sequence_names):
        comparison.notes.append(f"query sequences differ: {sorted(baseline.sequence_names)} vs "
                                f"{sorted(current.sequence_names)}")
    statistic = current.error_statistic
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
            comparison.checks.extend(_compare_method(name, base, cur, rules, scale, statistic))
    return comparison


def _fmt(value: float | None, metric: str) -> str:
    if value is None:
        return "–"
    if metric.startswith("storage"):
        from locbench.reports.tables import format_bytes

        return format_bytes(value)
    if metric == "failure rate":
        return f"{100 * value:.1f}%"
    if metric == "query frames":
        return f"{value:.0f}"
    return f"{value:.3g}" if abs(value) < 10 else f"{value:.1f}"


def _fmt_change(check: Check) -> str:
    if check.change is None:
        return "–"
    if check.metric == "failure rate":
        return f"{100 * check.change:+.1f} pts"
    if math.isinf(check.change):
        return "+inf"
    return f"{100 * check.change:+.1f}%"


def render_markdown(comparison: Comparison) -> str:
    """The verdict as Markdown for a pull-request comment: headline, rules, then a table."""
    rules = comparison.rules
    n = len(comparison.regressions)
    headline = "✅ PASS" if comparison.passed else f"❌ FAIL ({n} regression{'s' if n != 1 else ''})"
    lines = [f"## locbench gate: {headline}", "",
             f"baseline `{comparison.baseline}` → current `{comparison.current}`", "",
             "**Rules.** A metric regresses when it grows past both its relative limit and its "
             f"absolute floor: errors +{100 * rules.max_error_increase:g}% (floors "
             f"{rules.error_floor_m:g} m, {rules.rotation_floor_deg:g}°), latency "
             f"+{100 * rules.max_latency_increase:g}% (floor {rules.latency_floor_ms:g} ms), storage "
             f"+{100 * rules.max_storage_increase:g}% (floor {rules.storage_floor_bytes:g} B), failure "
             f"rate +{100 * rules.max_failure_rate_increase:g} percentage points. Latency: {comparison.latency_rule}.",
             ""]
    lines += [f"- {note}" for note in comparison.notes]
    if comparison.notes:
        lines.append("")
    lines += ["| Method | Check | Baseline | Current | Change | Limit | Verdict |",
              "|:---|:---|---:|---:|---:|---:|:---|"]
    for c in comparison.checks:
        current = _fmt(c.current, c.metric)
        if c.compared is not None and c.current is not None and c.compared != c.current:
            current += f" (→ {_fmt(c.compared, c.metric)})"
        verdict = VERDICT_MARKS[c.verdict] + (f": {c.note}" if c.note else "")
        lines.append(f"| {c.method} | {c.metric} | {_fmt(c.baseline, c.metric)} | {current} | "
                     f"{_fmt_change(c)} | {c.limit or '–'} | {verdict.replace('|', '/')} |")
    return "\n".join(lines) + "\n"
