"""Commands of the reports family, added to the main app by `register(app)`:

    locbench report DIR                 re-render reports/ of a finished run
    locbench compare BASELINE CURRENT   the regression gate (exit 0 pass, 1 regression, 2 bad input)

Bad input raises LocbenchError subclasses (ResultsError, ConfigError); the main CLI maps them to
exit code 2. The gate's verdict leaves through `typer.Exit(0 | 1)`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer



def report_command(
    run_dir: Path = typer.Argument(..., help="A finished run folder."),
    no_plots: bool = typer.Option(False, "--no-plots", help="Skip the PNG plots (faster)."),
) -> None:
    """Re-render the Markdown, HTML and JSON reports (and plots) of a finished run."""
    from locbench.reports.writer import write_reports

    paths = write_reports(run_dir, with_plots=not no_plots)
    for key in ("markdown", "html", "json"):
        typer.echo(f"{key}: {paths[key]}")
    plots = [p for k, p in paths.items() if k.startswith("plot:")]
    if plots:
        typer.echo(f"plots: {len(plots)} PNG in {plots[0].parent}")


def compare_command(
    baseline: Path = typer.Argument(..., help="Baseline run folder (or its results.json)."),
    current: Path = typer.Argument(..., help="Current run folder (or its results.json)."),
    max_error_increase: str = typer.Option("10%", help="Largest allowed growth of mean, median and p95 error: "
                                                       "'10%' or '0.1x' (a bare number is an error)."),
    max_latency_increase: str = typer.Option("10%", help="Smallest latency growth (ratio of medians) that is a "
                                                         "regression when also significant: '10%' or '0.1x'."),
    max_storage_increase: str = typer.Option("5%", help="Largest allowed growth of storage: '5%' or '0.05x'."),
    max_recall_drop: str = typer.Option("2%", help="Largest allowed drop of any recall figure, in percentage "
                                                   "points ('2%' or '2pt')."),
    max_failure_rate_increase: str = typer.Option("1%", help="Largest allowed growth of the failed-frame share, "
                                                             "in percentage points ('1%' or '1pt')."),
    error_floor_m: float = typer.Option(0.05, help="Translation error growth below this (m) never fails."),
    rotation_floor_deg: float = typer.Option(0.1, help="Rotation error growth below this (deg) never fails."),
    latency_floor_ms: float = typer.Option(0.2, help="Latency growth below this (ms) never fails."),
    latency_alpha: float = typer.Option(0.01, help="Significance level of the latency test (Mann-Whitney U)."),
    latency_measure: str = typer.Option("auto", help="auto (CPU time when both runs recorded it), cpu or wall."),
    storage_floor_bytes: float = typer.Option(4096, help="Storage growth below this (bytes) never fails."),
    allow_missing: bool = typer.Option(False, "--allow-missing", help="A method missing from CURRENT is not a "
                                                                      "regression."),
    allow_differences: bool = typer.Option(False, "--allow-differences",
                                           help="Compare runs that differ in config, data fingerprint, frames, "
                                                "seeds or threads (stated as warnings) instead of refusing."),
    out: Optional[Path] = typer.Option(None, "--out", help="Write the verdict as Markdown (PR comment)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the verdict as JSON."),
    append_report: bool = typer.Option(False, "--append-report",
                                       help="Fold the current run's tables (no images) into the Markdown."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Print only the headline."),
) -> None:
    """Gate CURRENT against BASELINE: exit 0 pass, 1 regression, 2 bad input or runs not comparable."""
    from locbench.reports.compare import GateRules, compare_runs, parse_limit, parse_points
    from locbench.results import load_run

    rules = GateRules(
        max_error_increase=parse_limit(max_error_increase, option="--max-error-increase"),
        max_latency_increase=parse_limit(max_latency_increase, option="--max-latency-increase"),
        max_storage_increase=parse_limit(max_storage_increase, option="--max-storage-increase"),
        max_recall_drop=parse_points(max_recall_drop, option="--max-recall-drop"),
        max_failure_rate_increase=parse_points(max_failure_rate_increase, option="--max-failure-rate-increase"),
        error_floor_m=error_floor_m, rotation_floor_deg=rotation_floor_deg, latency_floor_ms=latency_floor_ms,
        latency_alpha=latency_alpha, latency_measure=latency_measure, storage_floor_bytes=storage_floor_bytes,
        allow_missing_methods=allow_missing, allow_differences=allow_differences)
    current_run = load_run(current)
    comparison = compare_runs(load_run(baseline), current_run, rules)
    appendix = None
    if append_report:
        from locbench.reports.markdown import render_markdown

        appendix = render_markdown(current_run)  # no plots: a comment cannot show the run folder's files
    markdown = comparison.to_markdown(appendix=appendix)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(markdown)
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(comparison.to_json())
    typer.echo(markdown.splitlines()[0] if quiet else comparison.to_markdown())
    raise typer.Exit(comparison.exit_code)


def register(app: typer.Typer) -> None:
    """Add `report` and `compare` to the main `locbench` app."""
    app.command("report")(report_command)
    app.command("compare")(compare_command)
