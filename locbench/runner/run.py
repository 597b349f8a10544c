"""The run: open the dataset, then for each method fit (cached), reset and localize every query
frame under the same clock, writing results as they are produced.

A method that fails as a whole (fit error or timeout, a crash of its process, an early exit, or
more than `max_failed_fraction` failed query frames) is recorded with its reason and the other
methods still run; `locbench run` then exits 1."""

from __future__ import annotations

import json
import logging
import os
import traceback
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Callable

from locbench.config import dump_yaml
from locbench.errors import ConfigError, DatasetError, FitTimeoutError, FrameTimeoutError, MethodAbortedError, \
    ResultsError
from locbench.registry import DatasetOptions, Registry
from locbench.results import RunFolder, atomic_write_text, read_json, safe_name, write_json
from locbench.runner.config import (RESUMABLE_CHANGES, MethodEntry, RunConfig, cache_root, config_differences,
                                    resolve_method)
from locbench.runner.environment import apply_threads, build_manifest, peak_rss_bytes, reset_peak_rss, versions_now
from locbench.runner.fitcache import ContentHashStore, data_fingerprint
from locbench.runner.fitting import FitOutcome, fit_method
from locbench.runner.frames import run_sequence, truncate, warm_up
from locbench.runner.summary import ResultsBuilder, failed_share
from locbench.types import Dataset, Sequence

log = logging.getLogger("locbench.runner")
MAX_FILE_NAME = 200  # bytes of a sequence's file-name form


@dataclass
class RunOutcome:
    run_dir: Path
    results: dict


def open_run_dataset(config: RunConfig, registry: Registry, progress: bool = True, *,
                     require_query: bool = True) -> Dataset:
    """The run's dataset with its split overrides applied."""
    options = DatasetOptions(size=config.size, seed=config.seed, progress=progress,
                             cache_dir=Path(config.cache_dir).expanduser() if config.cache_dir else None,
                             params=dict(config.dataset_options))
    dataset = registry.open_dataset(config.dataset, options)
    s = config.splits
    if any(v is not None for v in (s.map, s.validation, s.query, s.query_every)):
        from locbench.datasets.splits import apply_split_overrides

        dataset = apply_split_overrides(dataset, map=s.map, validation=s.validation, query=s.query,
                                        query_every=s.query_every)
    if require_query and not dataset.split("query"):
        raise ConfigError(f"dataset {dataset.name!r} has no query sequences: give --query or --query-every")
    return dataset


def check_sequence_names(dataset: Dataset) -> None:
    """Sequence names become file names: two must not map to one file, none may be too long."""
    seen: dict[str, str] = {}
    for name in dataset.sequences:
        stem = safe_name(name)
        if len(stem.encode()) > MAX_FILE_NAME or "\0" in name:
            raise DatasetError(f"dataset {dataset.name!r}: sequence name {name[:40]!r}... is too long to name "
                               f"a file ({len(stem.encode())} bytes > {MAX_FILE_NAME})")
        other = seen.get(stem.lower())
        if other is not None:
            raise DatasetError(f"dataset {dataset.name!r}: sequences {other!r} and {name!r} would write the same "
                               f"files ({stem!r}); rename one")
        seen[stem.lower()] = name


def prepare_dataset(config: RunConfig, registry: Registry, *, progress: bool) -> tuple[Dataset, list[Sequence]]:
    """The dataset and the query sequences the run localizes (truncated to max_query_frames)."""
    dataset = open_run_dataset(config, registry, progress)
    check_sequence_names(dataset)
    return dataset, [truncate(s, config.max_query_frames) for s in dataset.split("query")]


def default_run_dir(config: RunConfig, root: Path = Path("runs")) -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    label = config.name or "-".join(e.name for e in config.method_entries())[:60]
    return root / f"{stamp}-{label}"


def should_isolate(config: RunConfig, registry: Registry, entries: list[MethodEntry], plugins: list | None) -> bool:
    """isolate 'auto': in a fresh process when every method (and what it is built from) comes from
    a plugin a fresh process loads too (a built-in or an entry point)."""
    if config.isolate != "auto":
        return bool(config.isolate)
    if not plugins:
        return False
    reloadable = {p.name for p in plugins if p.source in ("builtin", "entry point")}
    for entry in entries:
        spec, method_config = resolve_method(entry, registry)
        if any(node.spec.plugin not in reloadable for node in registry.closure(spec, method_config)):
            return False
    return True


def _prepare_folder(run_dir: Path, config: RunConfig, *, resume: bool, threads: int, plugins: list | None) -> RunFolder:
    """Create (or, resuming, check) the run folder: config.yaml and manifest.json."""
    resolved = json.loads(config.model_dump_json())
    if resume and (run_dir / "config.yaml").is_file():
        from locbench.config import load_yaml

        previous = load_yaml(run_dir / "config.yaml")
        differences = [d for d in config_differences(previous, resolved)
                       if d.split(":")[0].split(".")[0] not in RESUMABLE_CHANGES]
        if differences:
            raise ConfigError(f"{run_dir}: --resume with a different configuration: " + "; ".join(differences)
                              + ". Start a new run (another --out) to change it")
    elif run_dir.exists() and any(run_dir.iterdir()):
        if (run_dir / "results.json").exists() or (run_dir / "config.yaml").exists():
            raise ResultsError(f"{run_dir}: already holds a run; use --resume {run_dir} or another --out")
    run_dir.mkdir(parents=True, exist_ok=True)
    folder = RunFolder(run_dir)
    if resume:
        folder.remove_temporaries()  # left by a process killed between writing and renaming
    atomic_write_text(run_dir / "config.yaml", dump_yaml(resolved))
    manifest_path = run_dir / "manifest.json"
    if resume and manifest_path.is_file():
        manifest = read_json(manifest_path)
        manifest.setdefault("resumes", []).append(versions_now())
        write_json(manifest_path, manifest)
    else:
        write_json(manifest_path, build_manifest(config, threads, plugins))
    return folder


def run_benchmark(config: RunConfig, *, registry: Registry, out_dir: Path | None = None, resume: bool = False,
                  progress: bool = True, plugins: list | None = None,
                  echo: Callable[[str], None] | None = None) -> RunOutcome:
    """Run every method of `config` on its dataset and write the run folder. Returns the results.

    Bad method names and configs, and a dataset that cannot be opened, fail before the run folder
    is created. With resume=True and an existing out_dir, finished (method, sequence) pairs are kept
    and only the rest is computed; a changed configuration is refused. The reports (tables, plots)
    are rendered from the folder by `locbench.reports.write_reports`, as `locbench run` does."""
    say = echo or (lambda msg: log.info(msg))
    entries = config.method_entries()
    for e in entries:
        resolve_method(e, registry)  # bad names and configs fail first
    threads = apply_threads(config.threads)
    dataset, queries = prepare_dataset(config, registry, progress=progress)
    isolate = should_isolate(config, registry, entries, plugins)
    run_dir = Path(out_dir) if out_dir is not None else default_run_dir(config)
    folder = _prepare_folder(run_dir, config, resume=resume, threads=threads, plugins=plugins)
    _link_latest(run_dir)

    builder = ResultsBuilder(folder, config, dataset, queries, entries)
    content_hashes = ContentHashStore(cache_root(config) if config.use_fit_cache else None)
    builder.dataset_fingerprint = _dataset_fingerprint(dataset, content_hashes, folder)
    for entry in entries:
        for unit in config.seed_units:
            label = entry.name if unit is None else f"{entry.name} (seed {unit})"
            todo = [q for q in queries if not (resume and folder.has_sequence(entry.name, q.name, unit))]
            previous = folder.read_method(entry.name, unit) if resume else None
            if not todo and previous is not None and previous.get("status") in ("ok", "failed"):
                say(f"{label}: all sequences done, kept")
                continue
            if isolate:
                from locbench.runner.isolation import run_isolated

                died = run_isolated(config.model_dump_json(), entry.name, unit, folder, resume=resume,
                                    progress=progress, frame_timeout_s=config.frame_timeout_s,
                                    fit_timeout_s=config.fit_timeout_s)
                if died is not None:
                    say(f"{label}: FAILED: {died}")
                    record = folder.read_method(entry.name, unit) or _new_record(entry, None, None, config,
                                                                                 isolated=True)
                    folder.write_method(entry.name, {**record, "status": "failed", "isolated": True,
                                                     "error": f"isolated process: {died}"}, unit)
            else:
                run_method(config, entry, dataset, queries, folder, registry=registry, resume=resume,
                           progress=progress, say=say, builder=builder, seed=unit, content_hashes=content_hashes)
            builder.write()

    builder.write()
    _finish_calibration(run_dir / "manifest.json")
    return RunOutcome(run_dir, folder.read_results())  # what the file holds, the source of truth


def _dataset_fingerprint(dataset: Dataset, store: ContentHashStore, folder: RunFolder) -> str:
    """Content fingerprint of every split (names, frames, poses, scan bytes), so a comparison of two
    runs can tell whether they measured the same data; recorded in the manifest too."""
    fingerprint = data_fingerprint(dataset, store, roles=("map", "validation", "query"))
    manifest_path = folder.root / "manifest.json"
    manifest = read_json(manifest_path)
    if manifest.get("dataset_fingerprint") not in (None, fingerprint):
        log.warning("%s: the dataset's content changed since this run started", folder.root)
    manifest["dataset_fingerprint"] = fingerprint
    write_json(manifest_path, manifest)
    return fingerprint


def _new_record(entry: MethodEntry, spec, method_config, config: RunConfig, *, isolated: bool) -> dict:
    return {"localizer": spec.name if spec is not None else entry.localizer_name,
            "plugin": spec.plugin if spec is not None else None,
            "config": json.loads(method_config.model_dump_json()) if method_config is not None else entry.config,
            "trains": None, "sequential": bool(spec is not None and spec.sequential),
            "storage_bytes": None, "fit_seconds": None, "fit_cached": None, "peak_rss_bytes": None,
            "peak_rss_scope": "method" if isolated else "process", "isolated": isolated, "error": None}


def run_method(config: RunConfig, entry: MethodEntry, dataset: Dataset, queries: list[Sequence], folder: RunFolder, *,
               registry: Registry, resume: bool, progress: bool, say: Callable[[str], None],
               beat: Callable[[str], None] | None = None, builder: ResultsBuilder | None = None,
               isolated: bool = False, seed: int | None = None,
               content_hashes: ContentHashStore | None = None) -> None:
    """Fit (or load) one method and localize the query sequences it has not finished; record
    everything. Never raises for a failure of the method: it is written to methods/<method>.json.

    seed: the seed unit of a run of several seeds (None: the run's only seed, plain layout).
    isolated: this process runs only this method (its peak memory is the method's own).
    content_hashes: the run's content-hash store (the data is hashed once per run)."""
    beat = beat or (lambda phase="frame": None)
    spec, method_config = resolve_method(entry, registry)
    fit_seed = config.fit_seed(seed)
    todo = [q for q in queries if not (resume and folder.has_sequence(entry.name, q.name, seed))]
    record = {**_new_record(entry, spec, method_config, config, isolated=isolated), "seed": fit_seed}
    name = entry.name if seed is None else f"{entry.name} (seed {seed})"
    say(f"{name}: fitting on {len(dataset.split('map'))} map sequence(s)")
    reset_peak_rss()
    outcome: FitOutcome | None = None
    try:
        beat("fit")
        try:
            outcome = fit_method(spec, method_config, dataset, registry=registry, seed=fit_seed,
                                 threads=apply_threads(config.threads), device=config.device,
                                 cache_dir=cache_root(config), use_cache=config.use_fit_cache, progress=progress,
                                 fit_timeout_s=config.fit_timeout_s, selector=config.dataset,
                                 dataset_options=config.dataset_options, content_hashes=content_hashes)
        except SystemExit as exc:
            raise MethodAbortedError(f"fit() called sys.exit({exc.code!r})") from None
        localizer = outcome.localizer
        record.update({"trains": type(localizer).trains,
                       "sequential": bool(type(localizer).sequential if spec.sequential is None else spec.sequential),
                       "storage_bytes": int(localizer.storage_bytes()), "fit_seconds": outcome.fit_seconds,
                       "fit_cached": outcome.cached, "fit_key": outcome.key})
        say(f"{name}: {'loaded from cache' if outcome.cached else 'fitted'} "
            f"({outcome.fit_seconds:.1f} s fit), storage {record['storage_bytes']:,} bytes")
        folder.write_method(entry.name, {**record, "status": "running", "peak_rss_bytes": peak_rss_bytes()}, seed)
        if todo:
            beat("warmup")
            warm_up(localizer, todo[0], config.warmup_frames, timeout_s=config.frame_timeout_s)
        for seq in todo:
            beat("frame")
            records, outputs = run_sequence(localizer, seq, timeout_s=config.frame_timeout_s, progress=progress,
                                            label=f"{entry.name} {seq.name}", on_frame=beat)
            extra = {k: v for k, v in outputs.items() if k.endswith("poses")}
            folder.write_sequence(entry.name, seq.name, records, extra, seed)
            if builder is not None:
                builder.add(entry.name, seq.name, seed)
            say(f"{name} {seq.name}: {len(records)} frames, {sum(not r.ok for r in records)} failed")
            folder.write_method(entry.name, {**record, "status": "running", "peak_rss_bytes": peak_rss_bytes()}, seed)
            if builder is not None:
                builder.write()
        final = {**record, "status": "ok", "peak_rss_bytes": peak_rss_bytes()}
        too_many = _too_many_failures(folder, config, dataset, queries, entry, builder, seed)
        if too_many:
            say(f"{name}: FAILED: {too_many}")
            final.update(status="failed", error=too_many)
        folder.write_method(entry.name, final, seed)
    except KeyboardInterrupt:
        raise
    except (Exception, SystemExit) as exc:  # a failing method is recorded; the others still run
        short = isinstance(exc, (FitTimeoutError, FrameTimeoutError, MethodAbortedError))
        say(f"{name}: FAILED: {type(exc).__name__}: {exc}")
        folder.write_method(entry.name, {**record, "status": "failed",
                                         "error": f"{type(exc).__name__}: {exc}" if short
                                         else "".join(traceback.format_exception(exc)),
                                         "peak_rss_bytes": peak_rss_bytes()}, seed)
    finally:
        if outcome is not None:
            outcome.cleanup()


def _too_many_failures(folder: RunFolder, config: RunConfig, dataset: Dataset, queries: list[Sequence],
                       entry: MethodEntry, builder: ResultsBuilder | None, seed: int | None) -> str | None:
    """The reason a method fails as a whole for its failed frames, or None."""
    builder = builder or ResultsBuilder(folder, config, dataset, queries, [entry])
    done = [q.name for q in queries if folder.has_sequence(entry.name, q.name, seed)]
    records = [r for name in done for r in builder.records(entry.name, name, seed)]
    if not records:
        return None
    summary = {"frames": len(records), "failed_frames": sum(not r.ok for r in records)}
    share = failed_share(summary)
    if share > config.max_failed_fraction:
        reasons: dict[str, int] = {}
        for r in records:
            if not r.ok:
                reasons[r.reason.split(":")[0]] = reasons.get(r.reason.split(":")[0], 0) + 1
        top = ", ".join(f"{k} x{v}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1])[:3])
        return (f"{summary['failed_frames']} of {summary['frames']} query frames failed ({share:.0%} > "
                f"max_failed_fraction {config.max_failed_fraction:.0%}; {top})")
    return None


def _finish_calibration(manifest_path: Path) -> None:
    """Time the calibration workload again at the end, so latency gates see load during the run."""
    from locbench.runner.calibration import finish_calibration

    manifest = read_json(manifest_path)
    if "calibration" in manifest:
        manifest["calibration"] = finish_calibration(manifest["calibration"])
        write_json(manifest_path, manifest)


def _link_latest(run_dir: Path) -> None:
    """Point <parent>/latest at this run (best effort: not every filesystem has symlinks)."""
    link = run_dir.parent / "latest"
    try:
        if link.is_symlink() or not link.exists():
            tmp = run_dir.parent / f".latest-{os.getpid()}"
            if tmp.is_symlink():
                tmp.unlink()
            tmp.symlink_to(run_dir.name)
            os.replace(tmp, link)
    except OSError:
        pass


def fit_only(config: RunConfig, method: str, *, registry: Registry, progress: bool = True) -> FitOutcome:
    """Fit (or load) one method of the run config through the fit cache (`locbench train`)."""
    entries = {e.name: e for e in config.method_entries()}
    spec, method_config = resolve_method(entries.get(method) or MethodEntry(name=method), registry)
    threads = apply_threads(config.threads)
    dataset = open_run_dataset(config, registry, progress, require_query=False)
    return fit_method(spec, method_config, dataset, registry=registry, seed=config.fit_seeds[0], threads=threads,
                      device=config.device, cache_dir=cache_root(config), use_cache=config.use_fit_cache,
                      progress=progress, fit_timeout_s=config.fit_timeout_s, selector=config.dataset,
                      dataset_options=config.dataset_options)
