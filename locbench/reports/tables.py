"""Tables of a run, as the paper lays them out, plus renderers to Markdown and to `rich`.

- Accuracy: rows = query sequences + an "Average" row (mean of the sequence rows, as in the
  paper), columns = methods, cells = "t m, r°" with the mean error outdoors and the median error
  indoors. Single-shot and sequential methods get separate tables (the paper keeps MapNet and
  LSTM-Pose apart from single-shot methods).
- Methods: one row per method: kind, latency p50/p95, Hz, storage, fit time, peak memory, failed
  frames, place-recognition recall@1 where present.
- Recall: fraction of query frames within each (translation, rotation) threshold.

`*_data` functions return plain numbers (for report.json); `*_table` functions return `Table`s of
formatted cells; `table_to_markdown` / `table_to_rich` render them. rich is imported lazily.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from locbench.results import MethodResult, RunResults, stat

RECALL_THRESHOLDS = ("0.25m_2deg", "0.5m_5deg", "1m_10deg", "5m_10deg")
GROUPS = ((False, "Single-shot methods"), (True, "Sequential methods"))


@dataclass
class Table:
    """Formatted cells ready to render; `emphasis` holds (row, column) cells to show in bold."""

    title: str
    columns: list[str]
    rows: list[list[str]]
    emphasis: set[tuple[int, int]] = field(default_factory=set)
    notes: list[str] = field(default_factory=list)
    separator_before: set[int] = field(default_factory=set)  # row indices with a rule above


# ---------------------------------------------------------------------------------------------
# formatting helpers

def format_bytes(n: float | None) -> str:
    if n is None:
        return "–"
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if abs(value) < 1024 or unit == "GiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{value:.1f} GiB"


def format_seconds(s: float | None) -> str:
    if s is None:
        return "–"
    if s < 60:
        return f"{s:.1f} s"
    if s < 3600:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.2f} h"


def format_number(x: float | None, digits: int = 2, suffix: str = "") -> str:
    return "–" if x is None else f"{x:.{digits}f}{suffix}"


def format_percent(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.1f}%"


def format_metres(x: float | None) -> str:
    """A length with the precision it needs: millimetres below 0.1 m (icp's 3 mm is `3.3 mm`,
    not `0.00 m`), three decimals below 10 m, two above."""
    if x is None:
        return "–"
    if abs(x) < 0.1:
        return f"{1000 * x:.1f} mm"
    return f"{x:.3f} m" if abs(x) < 10 else f"{x:.2f} m"


def format_degrees(x: float | None) -> str:
    """An angle in degrees: three decimals below 1°, two above."""
    if x is None:
        return "–"
    return f"{x:.3f}°" if abs(x) < 1 else f"{x:.2f}°"


def with_interval(text: str, value: float | None, interval, formatter) -> str:
    """`text ± half-width` when `interval` = [low, high] is given (several seeds), else `text`."""
    if value is None or not isinstance(interval, (list, tuple)) or len(interval) != 2:
        return text
    half = (float(interval[1]) - float(interval[0])) / 2
    return f"{text} ± {formatter(half)}"


def method_kind(method: MethodResult) -> str:
    return "sequential" if method.sequential else "single"


# ---------------------------------------------------------------------------------------------
# accuracy

def _errors(stats: dict | None, statistic: str) -> tuple[float | None, float | None]:
    return stat(stats, "translation_error_m", statistic), stat(stats, "rotation_error_deg", statistic)


def _interval(stats: dict | None, group: str, key: str) -> list[float] | None:
    """`stats[group]["ci95"][key]` ([low, high], present with several seeds) or None."""
    value = ((stats or {}).get(group) or {}).get("ci95", {}).get(key) if isinstance(
        (stats or {}).get(group), dict) else None
    if isinstance(value, (list, tuple)) and len(value) == 2 and all(isinstance(v, (int, float)) for v in value):
        return [float(value[0]), float(value[1])]
    return None


def run_seeds(run: RunResults) -> list[int]:
    """The seeds a run measured (manifest `seeds`, else its `seed`)."""
    seeds = run.manifest.get("seeds") or run.raw.get("seeds")
    if isinstance(seeds, list) and seeds:
        return [int(s) for s in seeds]
    seed = run.manifest.get("seed")
    return [int(seed)] if isinstance(seed, (int, float)) and not isinstance(seed, bool) else []


def seeds_note(run: RunResults) -> str:
    seeds = run_seeds(run)
    if len(seeds) > 1:
        return (f"{len(seeds)} seeds ({', '.join(map(str, seeds))}): mean across seeds ± half-width of the "
                "95 % Student-t interval.")
    return f"One seed ({seeds[0] if seeds else '?'}): single measurements, no interval across seeds."


def accuracy_data(run: RunResults) -> dict[str, Any]:
    """Per-sequence and average errors of every method as plain numbers (None when unknown)."""
    statistic = run.error_statistic
    sequences = run.sequence_names
    methods: dict[str, Any] = {}
    for name, method in run.methods.items():
        per_seq = {}
        for seq in sequences:
            stats = method.sequences.get(seq) if method.ok else None
            t, r = _errors(stats, statistic)
            per_seq[seq] = {"translation_m": t, "rotation_deg": r,
                            "translation_ci95": _interval(stats, "translation_error_m", statistic),
                            "rotation_ci95": _interval(stats, "rotation_error_deg", statistic),
                            "frames": stat(stats, "frames"), "failed_frames": stat(stats, "failed_frames")}
        ts = [v["translation_m"] for v in per_seq.values()]
        rs = [v["rotation_deg"] for v in per_seq.values()]
        # The paper's Average row: the mean of the sequence rows (None when a row is unknown).
        average = {"translation_m": sum(ts) / len(ts) if ts and None not in ts else None,
                   "rotation_deg": sum(rs) / len(rs) if rs and None not in rs else None}
        methods[name] = {"kind": method_kind(method), "status": method.status,
                         "sequences": per_seq, "average": average}
    return {"statistic": statistic, "environment": run.environment, "sequences": sequences,
            "methods": methods}


def _accuracy_cell(entry: dict, method: MethodResult) -> str:
    if not method.ok:
        return "failed"
    t, r = entry.get("translation_m"), entry.get("rotation_deg")
    if t is None or r is None:
        return "–"
    marker = "†" if (entry.get("failed_frames") or 0) > 0 else ""
    t_text = with_interval(format_metres(t), t, entry.get("translation_ci95"), format_metres)
    r_text = with_interval(format_degrees(r), r, entry.get("rotation_ci95"), format_degrees)
    return f"{t_text}, {r_text}{marker}"


def accuracy_tables(run: RunResults) -> list[Table]:
    """One accuracy table per method group present (single-shot, sequential)."""
    data = accuracy_data(run)
    statistic = data["statistic"]
    tables = []
    for sequential, title in GROUPS:
        names = run.method_names(sequential)
        if not names:
            continue
        rows, emphasis = [], set()
        row_keys = [(seq, seq) for seq in data["sequences"]] + [("Average", None)]
        any_marker = False
        for r_index, (label, seq) in enumerate(row_keys):
            entries = [data["methods"][n]["sequences"][seq] if seq is not None else
                       data["methods"][n]["average"] for n in names]
            cells = [_accuracy_cell(e, run.methods[n]) for e, n in zip(entries, names)]
            any_marker = any_marker or any(c.endswith("†") for c in cells)
            rows.append([label, *cells])
            best = [e["translation_m"] for e, n in zip(entries, names)
                    if run.methods[n].ok and e["translation_m"] is not None]
            if len(names) > 1 and best:
                for c_index, (e, n) in enumerate(zip(entries, names)):
                    if run.methods[n].ok and e["translation_m"] == min(best):
                        emphasis.add((r_index, c_index + 1))
        notes = [f"{statistic.capitalize()} translation (m) and rotation (°) error over localized "
                 f"frames ({run.environment}: {statistic}, as in the paper); Average = mean of the "
                 "sequence rows; bold = lowest translation error.", seeds_note(run)]
        if any_marker:
            notes.append("† some frames of this sequence failed; they count as misses in recall "
                         "but not in these errors (see failed frames below).")
        tables.append(Table(f"{title}: {statistic} error", ["Sequence", *names], rows, emphasis,
                            notes, separator_before={len(rows) - 1}))
    return tables


# ---------------------------------------------------------------------------------------------
# per-method figures

def method_data(run: RunResults) -> list[dict[str, Any]]:
    """One plain-number record per method: latency, rate, storage, fit, memory, failures."""
    records = []
    for name, m in run.methods.items():
        s = m.summary if m.ok else {}  # "incomplete" methods keep the figures they have
        records.append({
            "method": name, "localizer": m.localizer, "kind": method_kind(m), "trains": m.trains,
            "status": m.status, "error": m.error,
            "latency_p50_ms": stat(s, "latency_ms", "p50"), "latency_p95_ms": stat(s, "latency_ms", "p95"),
            "latency_mean_ms": stat(s, "latency_ms", "mean"), "hz": stat(s, "hz"),
            "storage_bytes": m.storage_bytes, "fit_seconds": m.fit_seconds, "fit_cached": m.fit_cached,
            "peak_rss_bytes": m.peak_rss_bytes,
            "frames": stat(s, "frames"), "failed_frames": stat(s, "failed_frames"),
            "failure_reasons": s.get("failure_reasons") or {},
            "translation_error_m": {k: stat(s, "translation_error_m", k)
                                    for k in ("mean", "median", "rmse", "p90", "p95", "max")},
            "rotation_error_deg": {k: stat(s, "rotation_error_deg", k)
                                   for k in ("mean", "median", "rmse", "p90", "p95", "max")},
            "recall": {k: stat(s, "recall", k) for k in RECALL_THRESHOLDS},
            "place_recognition": s.get("place_recognition") if isinstance(s.get("place_recognition"), dict) else None,
            "rpe": s.get("rpe") if isinstance(s.get("rpe"), dict) else None,
        })
    return records


def _ordered(run: RunResults) -> list[str]:
    return run.method_names(False) + run.method_names(True)


def _failed_frames_cell(rec: dict) -> str:
    frames, failed = rec["frames"], rec["failed_frames"]
    if frames is None:
        return "–"
    failed = failed or 0
    text = f"{failed:.0f} / {frames:.0f}"
    if failed and rec["failure_reasons"]:
        top = max(rec["failure_reasons"].items(), key=lambda kv: kv[1])[0]
        text += f" ({top})"
    return text


def method_table(run: RunResults) -> Table:
    """Latency, rate, storage, fit time, memory and failures per method, single-shot first."""
    records = {r["method"]: r for r in method_data(run)}
    has_pr = any(r["place_recognition"] for r in records.values())
    columns = ["Method", "Kind", "p50 ms", "p95 ms", "Hz", "Storage", "Fit", "Peak RSS", "Failed"]
    if has_pr:
        columns.append("PR R@1")
    rows, separators = [], set()
    previous_kind = None
    for name in _ordered(run):
        rec = records[name]
        if previous_kind is not None and rec["kind"] != previous_kind:
            separators.add(len(rows))
        previous_kind = rec["kind"]
        if rec["status"] not in ("ok", "incomplete"):
            first_line = (rec["error"] or "").strip().splitlines()
            reason = first_line[-1][:80] if first_line else "no error text"
            row = [name, rec["kind"], f"failed: {reason}"] + ["–"] * (len(columns) - 3)
            row[5] = format_bytes(rec["storage_bytes"]) if rec["storage_bytes"] is not None else "–"
            rows.append(row)
            continue
        fit = "cached" if rec["fit_cached"] else format_seconds(rec["fit_seconds"])
        label = f"{name} (incomplete)" if rec["status"] == "incomplete" else name
        row = [label, rec["kind"], format_number(rec["latency_p50_ms"], 1),
               format_number(rec["latency_p95_ms"], 1), format_number(rec["hz"], 1),
               format_bytes(rec["storage_bytes"]), fit, format_bytes(rec["peak_rss_bytes"]),
               _failed_frames_cell(rec)]
        if has_pr:
            pr = rec["place_recognition"]
            row.append(format_percent(stat(pr, "recall@1")) if pr else "–")
        rows.append(row)
    notes = ["p50/p95: latency of one localize() call (ms); Hz = 1 / mean latency. Storage: what a "
             "deployment ships (weights, database, map). Peak RSS: peak memory of the method's process. "
             "Failed: failed / query frames (most common reason)."]
    if has_pr:
        notes.append("PR R@1: place-recognition recall@1, the top retrieved map frame lies within the "
                      "place-recognition radius.")
    return Table("Methods: time, storage, memory, failures", columns, rows, notes=notes,
                 separator_before=separators)


ERROR_COLUMNS = ("mean", "median", "rmse", "p95")


def error_table(run: RunResults) -> Table:
    """Mean, median, RMSE and p95 of translation and rotation error over all query frames of
    each method (± half-width of the 95 % interval across seeds when there are several)."""
    columns = ["Method", *[f"t {k}" for k in ERROR_COLUMNS], *[f"r {k}" for k in ERROR_COLUMNS]]
    rows = []
    for name in _ordered(run):
        method = run.methods[name]
        if not method.ok:
            rows.append([name] + ["failed"] * (len(columns) - 1))
            continue
        s = method.summary
        cells = [with_interval(format_metres(stat(s, "translation_error_m", k)), stat(s, "translation_error_m", k),
                               _interval(s, "translation_error_m", k), format_metres) for k in ERROR_COLUMNS]
        cells += [with_interval(format_degrees(stat(s, "rotation_error_deg", k)), stat(s, "rotation_error_deg", k),
                                _interval(s, "rotation_error_deg", k), format_degrees) for k in ERROR_COLUMNS]
        rows.append([name, *cells])
    return Table("Error statistics over all query frames", columns, rows,
                 notes=["t = translation error, r = rotation error, over localized frames; RMSE = root mean "
                        "square; p95 = 95th percentile.", seeds_note(run)])


def recall_table(run: RunResults) -> Table:
    """Fraction of all query frames localized within each threshold (failed frames are misses)."""
    records = {r["method"]: r for r in method_data(run)}
    has_pr = any(r["place_recognition"] for r in records.values())
    columns = ["Method", *[k.replace("m_", "m/").replace("deg", "°") for k in RECALL_THRESHOLDS]]
    if has_pr:
        columns += ["PR R@1", "PR R@1%"]
    rows, emphasis = [], set()
    for name in _ordered(run):
        rec = records[name]
        if rec["status"] not in ("ok", "incomplete"):
            rows.append([name] + ["failed"] * (len(columns) - 1))
            continue
        row = [name, *[format_percent(rec["recall"][k]) for k in RECALL_THRESHOLDS]]
        if has_pr:
            pr = rec["place_recognition"]
            row += ([format_percent(stat(pr, "recall@1")), format_percent(stat(pr, "recall@1%"))]
                    if pr else ["–", "–"])
        rows.append(row)
    for c_index, key in enumerate(RECALL_THRESHOLDS, start=1):
        values = [records[n]["recall"][key] for n in _ordered(run) if run.methods[n].ok]
        values = [v for v in values if v is not None]
        if len(rows) > 1 and values:
            for r_index, name in enumerate(_ordered(run)):
                if run.methods[name].ok and records[name]["recall"][key] == max(values):
                    emphasis.add((r_index, c_index))
    notes = ["Fraction of query frames within each translation/rotation threshold; failed frames "
             "count as misses. bold = highest."]
    if has_pr:
        notes.append("PR R@1 / R@1%: place-recognition recall of the top 1 / top 1% retrieved map frames.")
    return Table("Recall", columns, rows, emphasis, notes)


def rpe_table(run: RunResults) -> Table | None:
    """Relative pose error of sequential methods per distance (None when no method has one)."""
    records = {r["method"]: r for r in method_data(run) if r["rpe"] and run.methods[r["method"]].ok}
    if not records:
        return None
    distances: list[str] = []
    for rec in records.values():
        distances += [d for d in rec["rpe"] if d not in distances]
    rows = []
    for name, rec in records.items():
        cells = []
        for d in distances:
            t, r = stat(rec["rpe"], d, "translation_pct"), stat(rec["rpe"], d, "rotation_deg_per_m")
            cells.append("–" if t is None else f"{t:.2f}%, {r if r is not None else float('nan'):.4f}°/m")
        rows.append([name, *cells])
    return Table("Sequential methods: relative pose error", ["Method", *distances], rows,
                 notes=["Translation drift (% of distance) and rotation drift (°/m) over segments of "
                        "each length, averaged over the query sequences."])


def run_tables(run: RunResults) -> list[Table]:
    """Every table of a run, in report order."""
    rpe = rpe_table(run)
    return [*accuracy_tables(run), error_table(run), *([rpe] if rpe else []), method_table(run), recall_table(run)]


# ---------------------------------------------------------------------------------------------
# renderers

_MARKDOWN_SPECIALS = "\\`*[]|"


def escape_markdown(text: str) -> str:
    """Text safe inside a Markdown table cell or list item: Markdown specials (\\ ` * [ ] |) are
    backslash-escaped and HTML specials (& < >) become entities, so a method named `<b>x|y</b>`
    shows as such; newlines become spaces."""
    out = []
    for ch in str(text).replace("\r", " ").replace("\n", " "):
        if ch == "&":
            out.append("&amp;")
        elif ch == "<":
            out.append("&lt;")
        elif ch == ">":
            out.append("&gt;")
        elif ch in _MARKDOWN_SPECIALS:
            out.append("\\" + ch)
        else:
            out.append(ch)
    return "".join(out)


def table_to_markdown(table: Table, *, heading_level: int = 3) -> str:
    """GitHub-flavoured Markdown: a heading, the table, then its notes in italics."""
    lines = [f"{'#' * heading_level} {escape_markdown(table.title)}", ""]
    lines.append("| " + " | ".join(escape_markdown(c) for c in table.columns) + " |")
    lines.append("|" + "|".join([":---"] + ["---:"] * (len(table.columns) - 1)) + "|")
    for r, row in enumerate(table.rows):
        cells = []
        for c, cell in enumerate(row):
            text = escape_markdown(cell)
            cells.append(f"**{text}**" if (r, c) in table.emphasis else text)
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    for note in table.notes:
        lines.append(f"_{escape_markdown(note)}_  ")
    return "\n".join(lines).rstrip() + "\n"


def table_to_rich(table: Table):
    """A `rich.table.Table` of the same cells (best cells bold, rules before separated rows)."""
    from rich.markup import escape
    from rich.table import Table as RichTable

    out = RichTable(title=escape(table.title), caption=escape(" ".join(table.notes)) or None,
                    caption_justify="left")
    for c, column in enumerate(table.columns):
        out.add_column(escape(column), justify="left" if c == 0 else "right", no_wrap=c == 0)
    for r, row in enumerate(table.rows):
        cells = [f"[bold]{escape(cell)}[/bold]" if (r, c) in table.emphasis else escape(cell)
                 for c, cell in enumerate(row)]
        out.add_row(*cells, end_section=(r + 1) in table.separator_before)
    return out


def print_table(table: Table, console=None) -> None:
    """One table: a rich table on a terminal; plain Markdown when stdout is not one (CI logs,
    pipes), so no number or name is cut to fit 80 columns."""
    from rich.console import Console

    console = console or Console()
    if console.is_terminal:
        console.print(table_to_rich(table))
    else:
        console.print(table_to_markdown(table), markup=False, highlight=False, soft_wrap=True)


def print_tables(run_or_dir: RunResults | str, console=None) -> None:
    """Print a run's tables (for `locbench show DIR` and the end of `locbench run`)."""
    from rich.console import Console
    from rich.markup import escape

    from locbench.results import load_run

    run = run_or_dir if isinstance(run_or_dir, RunResults) else load_run(run_or_dir)
    console = console or Console()
    console.print(f"[bold]{escape(run.name)}[/bold]  dataset {escape(run.dataset)} ({run.environment}), "
                  f"{run.map_frames if run.map_frames is not None else '?'} map frames", soft_wrap=True)
    for table in run_tables(run):
        print_table(table, console)


print_run_tables = print_tables
