"""The `locbench` command line. The only place where errors become messages and exit codes:
0 ok, 1 failure (a method or the run failed, a regression), 2 bad usage or input.

Arguments are validated before any heavy library is imported, so `locbench --help` is fast.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import typer

from locbench.errors import (ConfigError, DatasetError, LocbenchError, PluginError, PoseError, ResultsError,
                             UnknownNameError)

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Compare LiDAR localizers on the same data, under the same clock.")

BAD_INPUT_ERRORS = (ConfigError, DatasetError, UnknownNameError, ResultsError, PluginError, PoseError)


def _version_callback(value: bool) -> None:
    if value:
        import locbench

        typer.echo(f"locbench {locbench.__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version_callback, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    """Compare LiDAR localizers on the same data, under the same clock."""


def _console():
    """stdout as rich sees it; when stdout is not a terminal (a CI log, a pipe) tables are printed
    as plain Markdown instead (see `locbench.reports.tables.print_table`), never cut to 80 columns."""
    from rich.console import Console

    return Console(stderr=False, highlight=False, soft_wrap=True)


PROGRESS_HELP = "Progress bars on a terminal, a line every 30 s otherwise; --no-progress: none."


def _split_list(value: Optional[str]) -> Optional[list[str]]:
    if value is None:
        return None
    items = [v.strip() for v in value.split(",") if v.strip()]
    return items or None


def _overrides(*, methods, dataset, quick, seed, threads, device, max_frames, map_, val, query, query_every,
               no_cache) -> dict:
    values: dict = {}
    if methods is not None:
        names = _split_list(methods)
        if not names:
            raise ConfigError("--methods: give at least one method name, e.g. --methods pointloc,vlad,icp")
        values["methods"] = names
    if dataset is not None:
        values["dataset"] = dataset
    if quick:
        values["size"] = "quick"
    if seed is not None:
        values["seed"] = seed
    if threads is not None:
        values["threads"] = threads
    if device is not None:
        values["device"] = device
    if max_frames is not None:
        values["max_query_frames"] = max_frames
    splits = {k: v for k, v in (("map", _split_list(map_)), ("validation", _split_list(val)),
                                ("query", _split_list(query)), ("query_every", query_every)) if v is not None}
    if splits:
        values["splits"] = splits
    if no_cache:
        values["use_fit_cache"] = False
    return values


@app.command()
def run(
    methods: Optional[str] = typer.Option(None, "--methods", "-m", help="Comma-separated method names."),
    dataset: Optional[str] = typer.Option(None, "--dataset", "-d",
                                          help="NAME (e.g. synthetic-town) or KIND:PATH (e.g. kitti:/data/kitti)."),
    config: Optional[Path] = typer.Option(None, "--config", "-c", help="Run config YAML (see configs/)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Run folder (default runs/<time>-<name>)."),
    resume: Optional[Path] = typer.Option(None, "--resume", help="Continue the run in this folder."),
    quick: bool = typer.Option(False, "--quick", help="Use the quick size of simulated worlds."),
    map_: Optional[str] = typer.Option(None, "--map", help="Map (training) sequences, comma-separated."),
    val: Optional[str] = typer.Option(None, "--val", help="Validation sequences, comma-separated."),
    query: Optional[str] = typer.Option(None, "--query", help="Query (test) sequences, comma-separated."),
    query_every: Optional[int] = typer.Option(None, "--query-every",
                                              help="Every K-th frame of each sequence is a query."),
    seed: Optional[int] = typer.Option(None, "--seed"),
    threads: Optional[int] = typer.Option(None, "--threads", help="Threads for every method (default: all)."),
    device: Optional[str] = typer.Option(None, "--device", help="auto, cpu or cuda."),
    max_frames: Optional[int] = typer.Option(None, "--max-frames", help="At most this many frames per query sequence."),
    no_cache: bool = typer.Option(False, "--no-cache", help="Fit again even when a cached fit exists."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help=PROGRESS_HELP),
) -> None:
    """Fit and run methods on a dataset; write the run folder and print the tables."""
    from locbench.runner import load_run_config

    if resume is not None:
        if out is not None and out != resume:
            raise ConfigError("give either --out or --resume, not both")
        if not (resume / "config.yaml").is_file():
            raise ResultsError(f"{resume}: no config.yaml, so there is no run to resume")
        config = resume / "config.yaml"
        out = resume
    overrides = _overrides(methods=methods, dataset=dataset, quick=quick, seed=seed, threads=threads, device=device,
                           max_frames=max_frames, map_=map_, val=val, query=query, query_every=query_every,
                           no_cache=no_cache)
    run_config = load_run_config(config, overrides)

    from locbench.plugins import load_plugins
    from locbench.runner import run_benchmark

    loaded = load_plugins()
    for entry in run_config.method_entries():  # unknown names fail before any data is generated
        loaded.registry.localizer(entry.localizer_name)
    console = _console()
    try:
        outcome = run_benchmark(run_config, registry=loaded.registry, out_dir=out, resume=resume is not None,
                                progress=progress, plugins=loaded.plugins, echo=lambda msg: console.print(f"[dim]{msg}[/dim]"))
    except KeyboardInterrupt:
        typer.echo("Interrupted: results written so far are kept; continue with --resume RUN_DIR.", err=True)
        raise typer.Exit(130) from None
    _print_tables(outcome.run_dir, console)
    console.print(f"\nRun folder: {outcome.run_dir}")
    failed = [m for m, r in outcome.results["methods"].items() if r.get("status") != "ok"]
    if failed:
        console.print(f"[red]failed methods: {', '.join(failed)}[/red] (tracebacks in {outcome.run_dir}/methods/)")
        raise typer.Exit(1)


def _print_tables(run_dir, console) -> None:
    from locbench.reports.tables import print_tables

    print_tables(run_dir, console)


@app.command()
def show(run_dir: Path = typer.Argument(..., help="A run folder.")) -> None:
    """Print the tables of a finished run."""
    from locbench.reports.runfolder import load_run

    run = load_run(run_dir)  # the guarded reader: a clear error for a folder that is not a run
    _print_tables(run, _console())


@app.command("list")
def list_names() -> None:
    """List the registered methods and datasets."""
    from locbench.plugins import load_plugins
    from locbench.reports.tables import Table, print_table

    registry = load_plugins().registry
    console = _console()
    print_table(Table("Methods", ["method", "plugin", "description"],
                      [[name, spec.plugin, spec.description] for name, spec in sorted(registry.localizers.items())]),
                console)
    print_table(Table("Datasets", ["dataset", "plugin", "select as", "description"],
                      [[name, spec.plugin, f"{name}:PATH" if spec.takes_path else name, spec.description]
                       for name, spec in sorted(registry.datasets.items())]), console)


@app.command()
def plugins() -> None:
    """List plugins: package version, where each came from, and what it registered."""
    from locbench.plugins import load_plugins
    from locbench.reports.tables import Table, print_table

    loaded = load_plugins()
    rows = []
    for p in loaded.plugins:
        registered = ", ".join([*p.localizers, *(f"dataset {d}" for d in p.datasets)]) or "(nothing)"
        rows.append([p.name, p.source, p.distribution or "-", p.version or "-", registered, p.location or "-"])
    print_table(Table("Plugins", ["plugin", "source", "package", "version", "registered", "location"], rows),
                _console())


@app.command()
def train(
    method: str = typer.Argument(..., help="Method to fit, e.g. pointloc."),
    dataset: Optional[str] = typer.Option(None, "--dataset", "-d"),
    config: Optional[Path] = typer.Option(None, "--config", "-c",
                                          help="Method config YAML (e.g. configs/pointloc/paper.yaml)."),
    quick: bool = typer.Option(False, "--quick"),
    map_: Optional[str] = typer.Option(None, "--map"),
    val: Optional[str] = typer.Option(None, "--val"),
    seed: Optional[int] = typer.Option(None, "--seed"),
    threads: Optional[int] = typer.Option(None, "--threads"),
    device: Optional[str] = typer.Option(None, "--device"),
    no_cache: bool = typer.Option(False, "--no-cache"),
    progress: bool = typer.Option(True, "--progress/--no-progress", help=PROGRESS_HELP),
) -> None:
    """Fit one method on a dataset's map split (through the fit cache that `run` uses)."""
    from locbench.runner import MethodEntry, RunConfig, fit_only
    from locbench.config import build_config

    overrides = _overrides(methods=None, dataset=dataset, quick=quick, seed=seed, threads=threads, device=device,
                           max_frames=None, map_=map_, val=val, query=None, query_every=None, no_cache=no_cache)
    entry = MethodEntry(name=method, config_file=str(config) if config else None)
    run_config = build_config(RunConfig, {**overrides, "methods": [entry.model_dump()]}, where="train options")
    from locbench.plugins import get_registry

    outcome = fit_only(run_config, method, registry=get_registry(), progress=progress)
    console = _console()
    what = "loaded from the fit cache" if outcome.cached else f"fitted in {outcome.fit_seconds:.1f} s"
    console.print(f"{method}: {what}; storage {outcome.localizer.storage_bytes():,} bytes; "
                  f"state in {outcome.state_dir}")


def _mount_subcommands() -> None:
    try:
        from locbench.datasets.cli import app as datasets_app
    except ImportError:
        datasets_app = None
    if datasets_app is not None:
        app.add_typer(datasets_app, name="datasets", help="List, inspect and generate datasets.")
    try:
        from locbench.reports.cli import register
    except ImportError:
        register = None
    if register is not None:
        register(app)


_mount_subcommands()


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `locbench` console script; returns the exit code.

    Typer handles usage errors itself (exit 2); library errors arrive here as LocbenchError."""
    try:
        app(args=argv, prog_name="locbench")
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BAD_INPUT_ERRORS as exc:
        typer.echo(f"error: {exc}", err=True)
        return 2
    except LocbenchError as exc:
        typer.echo(f"error: {exc}", err=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
