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

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False, rich_markup_mode=None,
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


def _overrides(*, dataset, quick, seed, threads, device, max_frames, map_, val, query, query_every,
               no_cache) -> dict:
    values: dict = {}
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


def _method_names(methods: Optional[str]) -> Optional[list[str]]:
    if methods is None:
        return None
    names = _split_list(methods)
    if not names:
        raise ConfigError("--methods: give at least one method name, e.g. --methods pointloc,vlad,icp")
    return names


def _load_plugins(strict: bool = False):
    from locbench.plugins import load_plugins

    loaded = load_plugins(strict=strict)
    for broken in loaded.broken:
        typer.echo(f"warning: {broken.message}", err=True)
    return loaded


def _check_available(loaded, entries, *, selected: set[str]) -> None:
    """Validate method entries (config and dependency closure). A method whose localizer a broken
    plugin may have held fails the run only when it is selected; otherwise it is a warning."""
    from locbench.runner import resolve_method

    for entry in entries:
        if entry.localizer_name not in loaded.registry.localizers and loaded.broken:
            message = (f"method {entry.name!r} ({entry.localizer_name!r}) is not registered, and "
                       + "; ".join(b.message for b in loaded.broken))
            if entry.name in selected:
                raise PluginError(message)
            typer.echo(f"warning: {message}", err=True)
            continue
        resolve_method(entry, loaded.registry)


@app.command()
def run(
    methods: Optional[str] = typer.Option(None, "--methods", "-m",
                                          help="Comma-separated method names (default: the config's methods)."),
    dataset: Optional[str] = typer.Option(None, "--dataset", "-d", show_default="synthetic-town",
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
    seed: Optional[int] = typer.Option(None, "--seed", show_default="0",
                                       help="Seed of the dataset generator and of every fit."),
    seeds: Optional[str] = typer.Option(None, "--seeds", help="Fit and run every method once per seed, e.g. "
                                        "0,1,2: results per seed and their mean with a 95 % interval."),
    threads: Optional[int] = typer.Option(None, "--threads", show_default="all cores",
                                          help="Threads for every method."),
    device: Optional[str] = typer.Option(None, "--device", show_default="auto", help="auto, cpu or cuda."),
    max_frames: Optional[int] = typer.Option(None, "--max-frames", help="At most this many frames per query sequence."),
    no_cache: bool = typer.Option(False, "--no-cache", help="Fit again even when a cached fit exists; keep nothing."),
    strict_plugins: bool = typer.Option(False, "--strict-plugins", help="Fail when any plugin fails to load."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help=PROGRESS_HELP),
) -> None:
    """Fit and run methods on a dataset; write the run folder and print the tables."""
    from locbench.runner import load_run_config, select_methods

    if resume is not None:
        if out is not None and out != resume:
            raise ConfigError("give either --out or --resume, not both")
        if not (resume / "config.yaml").is_file():
            raise ResultsError(f"{resume}: no config.yaml, so there is no run to resume")
        config = resume / "config.yaml"
        out = resume
    overrides = _overrides(dataset=dataset, quick=quick, seed=seed, threads=threads, device=device,
                           max_frames=max_frames, map_=map_, val=val, query=query, query_every=query_every,
                           no_cache=no_cache)
    if seeds is not None:
        try:
            overrides["seeds"] = [int(s) for s in _split_list(seeds) or []]
        except ValueError:
            raise ConfigError(f"--seeds: expected comma-separated integers such as 0,1,2, got {seeds!r}") from None
    run_config = load_run_config(config, overrides)
    names = _method_names(methods)

    from locbench.runner import run_benchmark

    loaded = _load_plugins(strict_plugins)
    selected = set(names or [e.name for e in run_config.method_entries()])
    # The config's own methods are checked, selected or not; then the selection (unknown names
    # fail here, before any data is generated).
    _check_available(loaded, run_config.method_entries(), selected=selected)
    if names is not None:
        run_config = select_methods(run_config, names)
        _check_available(loaded, run_config.method_entries(), selected=selected)
    console = _console()
    try:
        outcome = run_benchmark(run_config, registry=loaded.registry, out_dir=out, resume=resume is not None,
                                progress=progress, plugins=loaded.plugins, echo=lambda msg: console.print(f"[dim]{msg}[/dim]"))
    except KeyboardInterrupt:
        typer.echo("Interrupted: results written so far are kept; continue with --resume RUN_DIR.", err=True)
        raise typer.Exit(130) from None
    if run_config.reports:
        from locbench.reports import write_reports

        try:
            write_reports(outcome.run_dir)
        except Exception as exc:  # a report failure never loses the results
            console.print(f"reports: FAILED ({type(exc).__name__}: {exc}); results.json is intact")
    _print_tables(outcome.run_dir, console)
    console.print(f"\nRun folder: {outcome.run_dir}")
    failed = {m: r for m, r in outcome.results["methods"].items() if r.get("status") != "ok"}
    missing = [e.name for e in run_config.method_entries() if e.name not in outcome.results["methods"]]
    if failed or missing:
        for name, record in failed.items():
            reason = (record.get("error") or record.get("status") or "").strip().splitlines()
            console.print(f"[red]{name}: {record.get('status')}[/red]: {reason[-1] if reason else ''}")
        for name in missing:
            console.print(f"[red]{name}: no result recorded[/red]")
        console.print(f"[red]failed methods: {', '.join([*failed, *missing])}[/red] "
                      f"(details in {outcome.run_dir}/methods/)")
        raise typer.Exit(1)


def _print_tables(run_dir, console) -> None:
    from locbench.reports.tables import print_tables

    print_tables(run_dir, console)


@app.command()
def show(run_dir: Path = typer.Argument(..., help="A run folder.")) -> None:
    """Print the tables of a finished run."""
    from locbench.results import load_run

    run = load_run(run_dir)  # the guarded reader: a clear error for a folder that is not a run
    _print_tables(run, _console())


@app.command("list")
def list_names() -> None:
    """List the registered methods and datasets."""
    from locbench.reports.tables import Table, print_table

    registry = _load_plugins().registry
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
    from locbench.reports.tables import Table, print_table

    loaded = _load_plugins()
    rows = []
    for p in loaded.plugins:
        registered = ", ".join([*p.localizers, *(f"dataset {d}" for d in p.datasets)]) or "(nothing)"
        rows.append([p.name, p.source, p.distribution or "-", p.version or "-", registered, p.location or "-"])
    for b in loaded.broken:
        rows.append([b.name, "entry point", "-", "-", f"BROKEN: {b.message}", b.module])
    print_table(Table("Plugins", ["plugin", "source", "package", "version", "registered", "location"], rows),
                _console())


@app.command()
def train(
    method: str = typer.Argument(..., help="Method to fit, e.g. pointloc."),
    dataset: Optional[str] = typer.Option(None, "--dataset", "-d", show_default="synthetic-town",
                                          help="NAME or KIND:PATH, as for `run`."),
    config: Optional[Path] = typer.Option(None, "--config", "-c",
                                          help="Method config YAML (e.g. configs/pointloc/paper.yaml)."),
    quick: bool = typer.Option(False, "--quick", help="Use the quick size of simulated worlds."),
    map_: Optional[str] = typer.Option(None, "--map", help="Map (training) sequences, comma-separated."),
    val: Optional[str] = typer.Option(None, "--val", help="Validation sequences, comma-separated."),
    seed: Optional[int] = typer.Option(None, "--seed", show_default="0", help="Seed of the dataset and the fit."),
    threads: Optional[int] = typer.Option(None, "--threads", show_default="all cores", help="Threads of the fit."),
    device: Optional[str] = typer.Option(None, "--device", show_default="auto", help="auto, cpu or cuda."),
    no_cache: bool = typer.Option(False, "--no-cache", help="Fit again even when a cached fit exists."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help=PROGRESS_HELP),
) -> None:
    """Fit one method on a dataset's map split (through the fit cache that `run` uses)."""
    from locbench.config import build_config
    from locbench.runner import MethodEntry, RunConfig, fit_only

    overrides = _overrides(dataset=dataset, quick=quick, seed=seed, threads=threads, device=device,
                           max_frames=None, map_=map_, val=val, query=None, query_every=None, no_cache=no_cache)
    entry = MethodEntry(name=method, config_file=str(config) if config else None)
    run_config = build_config(RunConfig, {**overrides, "methods": [entry.model_dump()]}, where="train options")
    outcome = fit_only(run_config, method, registry=_load_plugins().registry, progress=progress)
    console = _console()
    what = "loaded from the fit cache" if outcome.cached else f"fitted in {outcome.fit_seconds:.1f} s"
    console.print(f"{method}: {what}; storage {outcome.localizer.storage_bytes():,} bytes; "
                  f"state in {outcome.state_dir}")


cache_app = typer.Typer(no_args_is_help=True, rich_markup_mode=None, help="Show and free the fit and simulation caches.")
app.add_typer(cache_app, name="cache")


def _cache_root(cache_dir: Optional[Path]) -> Path:
    from locbench.runner import cache_root

    return Path(cache_dir).expanduser() if cache_dir else cache_root()


def _worlds(root: Path) -> list[tuple[Path, int, float]]:
    """(folder, bytes, mtime) of the cached simulated worlds."""
    from locbench.runner.fitcache import directory_bytes

    sim = root / "sim"
    if not sim.is_dir():
        return []
    return [(p, directory_bytes(p), p.stat().st_mtime) for p in sorted(sim.iterdir())
            if p.is_dir() and not p.name.startswith(".")]


@cache_app.command("list")
def cache_list(cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", show_default="$LOCBENCH_CACHE_DIR "
                                                        "or ~/.cache/locbench", help="The cache root.")) -> None:
    """List cached fits (method, key, size, fit time, last use) and simulated worlds."""
    from datetime import datetime

    from locbench.reports.tables import format_bytes
    from locbench.runner import FitCache

    root = _cache_root(cache_dir)
    entries = FitCache(root).entries()
    typer.echo(f"fit cache: {root / 'fits'} ({len(entries)} entries, "
               f"{format_bytes(sum(e.size_bytes for e in entries))})")
    for e in entries:
        used = datetime.fromtimestamp(e.last_used).strftime("%Y-%m-%d %H:%M")
        fit = f"{e.fit_seconds:.1f} s" if isinstance(e.fit_seconds, (int, float)) else "?"
        typer.echo(f"  {e.method:24s} {e.key}  {format_bytes(e.size_bytes):>10s}  fit {fit:>9s}  last used {used}")
    worlds = _worlds(root)
    typer.echo(f"simulated worlds: {root / 'sim'} ({len(worlds)}, {format_bytes(sum(w[1] for w in worlds))})")
    for path, size, mtime in worlds:
        typer.echo(f"  {path.name:48s} {format_bytes(size):>10s}  made {datetime.fromtimestamp(mtime):%Y-%m-%d %H:%M}")


@cache_app.command("prune")
def cache_prune(
    older_than: Optional[str] = typer.Option(None, "--older-than", help="Only entries last used longer ago "
                                             "than this (e.g. 30d, 12h)."),
    method: Optional[str] = typer.Option(None, "--method", help="Only fits of this method."),
    worlds: bool = typer.Option(False, "--worlds", help="Also remove simulated worlds (made longer ago than "
                                "--older-than; regenerated when next used)."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Say what would be removed; remove nothing."),
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", show_default="$LOCBENCH_CACHE_DIR "
                                             "or ~/.cache/locbench", help="The cache root."),
) -> None:
    """Remove cached fits (all, or by age and method) and, with --worlds, simulated worlds."""
    import shutil
    import time

    from locbench.reports.tables import format_bytes
    from locbench.runner import FitCache
    from locbench.runner.fitcache import parse_age

    root = _cache_root(cache_dir)
    age = parse_age(older_than) if older_than is not None else None
    removed = FitCache(root).prune(older_than_s=age, method=method, dry_run=dry_run)
    freed = sum(e.size_bytes for e in removed)
    verb = "would remove" if dry_run else "removed"
    for e in removed:
        typer.echo(f"{verb} fit {e.method}-{e.key} ({format_bytes(e.size_bytes)})")
    if worlds:
        now = time.time()
        for path, size, mtime in _worlds(root):
            if age is None or now - mtime > age:
                if not dry_run:
                    shutil.rmtree(path, ignore_errors=True)
                freed += size
                typer.echo(f"{verb} world {path.name} ({format_bytes(size)})")
    typer.echo(f"{verb} {format_bytes(freed)}")


def _mount_subcommands() -> None:
    from locbench.datasets.cli import app as datasets_app
    from locbench.reports.cli import register as register_reports
    from locbench.sim.cli import register as register_generate
    from locbench.studies.cli import register as register_studies

    register_generate(datasets_app)
    app.add_typer(datasets_app, name="datasets", help="List, inspect and generate datasets.")
    register_reports(app)
    register_studies(app)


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
