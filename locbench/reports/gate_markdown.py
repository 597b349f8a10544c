"""The gate's verdict as a pull-request comment (GitHub-flavoured Markdown).

Order: a one-line headline with counts, both commit SHAs, warnings and config differences, the
regressions (and improvements) as a table, then the passed checks and the rules folded in
<details>. Numbers keep their precision (millimetres for small errors), names are escaped, and no
image is linked (a comment cannot show files of the run folder; they are in the uploaded artifact).
"""

from __future__ import annotations

import math
from collections import Counter

from locbench.reports.compare import IMPROVED, INFO, PASS, REGRESSION, VERDICT_MARKS, Check, Comparison
from locbench.reports.tables import escape_markdown, format_bytes, format_degrees, format_metres


def format_value(value: float | None, unit: str) -> str:
    """A check's value in its unit with enough digits (mm below 0.1 m, bytes as KiB/MiB)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    if unit == "m":
        return format_metres(value)
    if unit == "°":
        return format_degrees(value)
    if unit == "%":
        return f"{100 * value:.1f}%"
    if unit == "B":
        return format_bytes(value)
    if unit == "ms":
        return f"{value:.3g} ms" if abs(value) < 10 else f"{value:.1f} ms"
    return f"{value:.4g}"


def format_change(check: Check) -> str:
    if check.change is None:
        return "–"
    if math.isinf(check.change):
        return "+inf"
    if check.change_kind == "points":
        return f"{100 * check.change:+.1f} pts"
    if check.change_kind == "absolute":
        return format_value(check.change, check.unit)
    return f"{100 * check.change:+.1f}%"


def format_interval(check: Check) -> str:
    if check.ci95 is None:
        return "–"
    low, high = check.ci95
    if check.metric.startswith("latency"):
        return f"×{low:.3f} … ×{high:.3f}"
    if check.unit == "%":
        return f"{100 * low:+.1f} … {100 * high:+.1f} pts"
    return f"{format_value(low, check.unit)} … {format_value(high, check.unit)}"


def _p(check: Check) -> str:
    if check.p_value is None:
        return "–"
    return f"{check.p_value:.2g}" if check.p_value >= 1e-4 else f"{check.p_value:.0e}"


def _table(checks: list[Check]) -> list[str]:
    lines = ["| Method | Check | Baseline | Current | Change | 95% interval of the change | p | Limit | Verdict |",
             "|:---|:---|---:|---:|---:|---:|---:|:---|:---|"]
    for c in checks:
        verdict = VERDICT_MARKS[c.verdict] + (f": {c.note}" if c.note else "")
        cells = [c.method, c.metric, format_value(c.baseline, c.unit), format_value(c.current, c.unit),
                 format_change(c), format_interval(c), _p(c), c.limit or "–", verdict]
        lines.append("| " + " | ".join(escape_markdown(cell) for cell in cells) + " |")
    return lines


def headline(comparison: Comparison) -> str:
    regressions = comparison.regressions
    decided = [c for c in comparison.checks if c.verdict != INFO]
    if regressions:
        per_method = Counter(c.method for c in regressions)
        detail = ", ".join(f"{escape_markdown(m)}: {n}" for m, n in per_method.items())
        text = (f"❌ FAIL: {len(regressions)} regression{'s' if len(regressions) != 1 else ''} in "
                f"{len(per_method)} method{'s' if len(per_method) != 1 else ''} ({detail})")
    else:
        text = "✅ PASS: no regression"
    text += f"; {sum(c.verdict == PASS for c in decided)} of {len(decided)} checks passed"
    if comparison.improvements:
        text += f", {len(comparison.improvements)} improved"
    if comparison.warnings:
        text += f"; ⚠️ {len(comparison.warnings)} warning{'s' if len(comparison.warnings) != 1 else ''}"
    return f"## locbench gate: {text}"


def _rules(comparison: Comparison) -> list[str]:
    r = comparison.rules
    return ["<details><summary>Rules</summary>", "",
            f"- Errors (paired on the frames both runs localized): a regression when the paired bootstrap "
            f"95% interval of the change lies above 0 and the growth exceeds +{100 * r.max_error_increase:g}% "
            f"and {r.error_floor_m:g} m / {r.rotation_floor_deg:g}°; p = Wilcoxon signed-rank.",
            f"- Recall at each threshold and failed frames (paired, failed = miss): a significant drop of "
            f"more than {100 * r.max_recall_drop:g} points / growth of more than "
            f"{100 * r.max_failure_rate_increase:g} points. Place-recognition recall: a drop of more than "
            f"{100 * r.max_recall_drop:g} points.",
            f"- Latency: {comparison.latency_rule}; a regression when p < {r.latency_alpha:g}, the ratio of "
            f"medians exceeds ×{1 + r.max_latency_increase:g} and the medians differ by more than "
            f"{r.latency_floor_ms:g} ms.",
            f"- Storage: +{100 * r.max_storage_increase:g}% and {r.storage_floor_bytes:g} B.",
            "", "</details>"]


def render_gate_markdown(comparison: Comparison, *, appendix: str | None = None) -> str:
    """The whole comment; `appendix` (e.g. the current run's tables) is added folded at the end."""
    lines = [headline(comparison), ""]
    base_sha = f"`{comparison.baseline_sha[:12]}`" if comparison.baseline_sha else "(no commit recorded)"
    cur_sha = f"`{comparison.current_sha[:12]}`" if comparison.current_sha else "(no commit recorded)"
    lines += [f"baseline {base_sha} (`{comparison.baseline}`) → current {cur_sha} (`{comparison.current}`)", ""]
    if comparison.warnings:
        lines += ["**⚠️ Warnings: these runs are not like for like**", ""]
        lines += [f"- {escape_markdown(w)}" for w in comparison.warnings] + [""]
    if comparison.config_differences:
        lines += ["**Method configs differ** (current against baseline):", ""]
        lines += [f"- {escape_markdown(d)}" for d in comparison.config_differences] + [""]
    regressions = comparison.regressions
    if regressions:
        lines += ["### Regressions", ""] + _table(regressions) + [""]
    if comparison.improvements:
        lines += ["### Improvements", ""] + _table(comparison.improvements) + [""]
    rest = [c for c in comparison.checks if c.verdict not in (REGRESSION, IMPROVED)]
    if rest:
        lines += [f"<details><summary>Passed and informational checks ({len(rest)})</summary>", ""]
        lines += _table(rest) + ["", "</details>", ""]
    lines += _rules(comparison)
    if appendix:
        lines += ["", "<details><summary>Full report of the current run (plots are in the uploaded "
                  "run-folder artifact)</summary>", "", appendix.rstrip(), "", "</details>"]
    return "\n".join(lines).rstrip() + "\n"
