"""Commands of the reports family, added to the main app by `register(app)`:

    locbench report DIR                 re-render reports/ of a finished run
    locbench compare BASELINE CURRENT   the regression gate (exit 0 pass, 1 regression, 2 bad input)

Bad input raises LocbenchError subclasses (ResultsError, ConfigError); the main CLI maps them to
exit code 2. The gate's verdict leaves through `typer.Exit(0 | 1)`.
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Optional

import typer

from locbench.errors import ConfigError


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
    max_error_increase: str = typer.Option("10%", help="Largest allowed growth of translation/rotation error."),
    max_latency_increase: str = typer.Option("25%", help="Largest allowed growth of median latency."),
    max_storage_increase: str = typer.Option("5%", help="Largest allowed growth of storage."),
    max_failure_rate_increase: str = typer.Option("1%", help="Largest allowed growth of the failed-frame share "
                                                             "(percentage points)."),
    error_floor_m: float = typer.Option(0.05, help="Translation error growth below this (m) never fails."),
    rotation_floor_deg: float = typer.Option(0.1, help="Rotation error growth below this (deg) never fails."),
    latency_floor_ms: float = typer.Option(0.5, help="Latency growth below this (ms) never fails."),
    storage_floor_bytes: float = typer.Option(4096, help="Storage growth below this (bytes) never fails."),
    allow_missing: bool = typer.Option(False, "--allow-missing", help="A method missing from CURRENT is not a "
                                                                      "regression."),
    out: Optional[Path] = typer.Option(None, "--out", help="Write the verdict as Markdown (PR comment)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write the verdict as JSON."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Print only the headline."),
) -> None:
    """Gate CURRENT against BASELINE: exit 0 pass, 1 regression, 2 bad input."""
    from locbench.reports.compare import GateRules, compare_runs, parse_percent
    from locbench.reports.runfolder import load_run

    rules = GateRules(
        max_error_increase=parse_percent(max_error_increase, option="--max-error-increase"),
        max_latency_increase=parse_percent(max_latency_increase, option="--max-latency-increase"),
        max_storage_increase=parse_percent(max_storage_increase, option="--max-storage-increase"),
        max_failure_rate_increase=parse_percent(max_failure_rate_increase, option="--max-failure-rate-increase"),
        error_floor_m=error_floor_m, rotation_floor_deg=rotation_floor_deg, latency_floor_ms=latency_floor_ms,
        storage_floor_bytes=storage_floor_bytes, allow_missing_methods=allow_missing)
    comparison = compare_runs(load_run(baseline), load_run(current), rules)
    markdown = comparison.to_markdown()
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(markdown)
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(comparison.to_json())
    typer.echo(markdown.splitlines()[0] if quiet else markdown)
    raise typer.Exit(comparison.exit_code)


def register(app: typer.Typer) -> None:
    """Add `report` and `compare` to the main `locbench` app."""
    app.command("report")(report_command)
    app.command("compare")(compare_command)
