"""Commands of the reports family, added to the main app by `register(app)`:

    locbench report DIR                 re-render reports/ of a finished run
    locbench compare BASELINE CURRENT   the regression gate (exit 0 pass, 1 regression, 2 bad input)
    locbench scale --methods ...        the O(1)-vs-O(n) study (scale.json, scale.md, scale.png)

Bad input raises LocbenchError subclasses (ResultsError, ConfigError); the main CLI maps them to
exit code 2. The gate's verdict leaves through `typer.Exit(0 | 1)`.
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Optional

import typer

from locbench.errors import ConfigError


def _parse_sizes(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise ConfigError(f"--sizes: expected comma-separated integers such as 250,500,1000, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise ConfigError(f"--sizes: map sizes must be positive, got {text!r}")
    return sizes


def _parse_options(items: list[str] | None) -> dict:
    """KEY=VALUE pairs; values are read as YAML scalars (numbers, booleans, strings)."""
    import yaml

    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--dataset-option: expected KEY=VALUE, got {item!r}")
        out[key.strip()] = yaml.safe_load(value)
    return out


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
    from locbench.reports.runfolder import load_run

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


def scale_command(
    methods: str = typer.Option(..., "--methods", "-m", help="Comma-separated method names."),
    sizes: str = typer.Option("250,500,1000,2000", "--sizes", help="Map sizes in frames, comma-separated."),
    dataset: str = typer.Option("synthetic-town", "--dataset", "-d", help="NAME or KIND:PATH."),
    quick: bool = typer.Option(False, "--quick", help="Use the quick size of simulated worlds."),
    dataset_option: Optional[list[str]] = typer.Option(None, "--dataset-option",
                                                       help="KEY=VALUE for the dataset (e.g. traversals=40); "
                                                            "repeatable."),
    config: Optional[Path] = typer.Option(None, "--config", "-c",
                                          help="YAML mapping method name -> config overrides "
                                               "(e.g. fewer epochs: scaling needs time and storage, not accuracy)."),
    queries: int = typer.Option(10, "--queries", min=1, help="Query scans timed at each size."),
    repeats: int = typer.Option(3, "--repeats", min=1, help="Timed passes over the query scans."),
    seed: int = typer.Option(0, "--seed"),
    threads: Optional[int] = typer.Option(None, "--threads", min=1),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output folder (default runs/scale-<time>)."),
    progress: bool = typer.Option(True, "--progress/--no-progress",
                                  help="Progress bars on a terminal, a line every 30 s otherwise; --no-progress: none."),
) -> None:
    """Fit methods on maps of growing size; report how query time and storage grow (O(1) vs O(n))."""
    from locbench.config import load_yaml
    from locbench.registry import DatasetOptions
    from locbench.reports.scale import ScaleOptions, run_scaling_study, scale_markdown, write_scale_outputs

    names = [m.strip() for m in methods.split(",") if m.strip()]
    if not names:
        raise ConfigError("--methods: give at least one method name, e.g. --methods pointloc,vlad")
    options = ScaleOptions(sizes=_parse_sizes(sizes), queries=queries, repeats=repeats, seed=seed, threads=threads)
    method_configs = load_yaml(config) if config else {}
    if any(not isinstance(v, dict) for v in method_configs.values()):
        raise ConfigError(f"{config}: expected a mapping of method name -> config overrides")
    from locbench.plugins import get_registry

    registry = get_registry()
    for name in names:  # unknown names fail before any data is generated
        registry.localizer(name)
    if threads is not None:
        try:
            from locbench.runner import apply_threads
        except ImportError:
            apply_threads = None
        if apply_threads is not None:
            apply_threads(threads)
    data = registry.open_dataset(dataset, DatasetOptions(size="quick" if quick else "default", seed=seed,
                                                         progress=progress, params=_parse_options(dataset_option)))
    result = run_scaling_study(data, names, registry, options=options, method_configs=method_configs,
                               echo=lambda msg: typer.echo(msg, err=True))
    out_dir = out or Path("runs") / f"scale-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    paths = write_scale_outputs(result, out_dir)
    typer.echo(scale_markdown(result))
    typer.echo(f"written: {', '.join(str(p) for p in paths.values())}")


def register(app: typer.Typer) -> None:
    """Add `report`, `compare` and `scale` to the main `locbench` app."""
    app.command("report")(report_command)
    app.command("compare")(compare_command)
    app.command("scale")(scale_command)
