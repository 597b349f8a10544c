"""Fitting a method: the one place that builds a `FitContext` and fits (or loads from the fit
cache) a localizer. The runner, `locbench.testing`, the scaling study and the benchmarks call it.

What a fit is handed is sealed: the map sequences, the validation split and the dataset's
metadata of `FIT_METADATA_KEYS`, never the dataset object (from which the query split's poses,
scans and paths could be read)."""

from __future__ import annotations

import json
import logging
import random
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from locbench.config import StrictModel
from locbench.errors import LocalizerError
from locbench.protocols import FIT_METADATA_KEYS, FitContext, Localizer
from locbench.registry import LocalizerSpec, Registry
from locbench.results import write_json
from locbench.runner.deadline import Deadline
from locbench.runner.fitcache import ContentHashStore, FitCache, data_fingerprint, dataset_descriptor, fit_key
from locbench.types import Dataset

log = logging.getLogger("locbench.runner")


def fit_metadata(dataset: Dataset) -> dict:
    """The dataset facts a fit may read (FIT_METADATA_KEYS): never a path or the query split."""
    meta = {k: dataset.metadata[k] for k in FIT_METADATA_KEYS if k in dataset.metadata}
    meta.setdefault("name", dataset.name)
    meta.setdefault("environment", dataset.environment)
    return meta


def build_fit_context(dataset: Dataset, work_dir: Path, *, seed: int = 0, device: str = "auto",
                      threads: int | None = None, progress: bool = True) -> FitContext:
    """The FitContext of a fit on `dataset`: validation split, sealed metadata, settings."""
    return FitContext(work_dir=Path(work_dir), seed=seed, validation=dataset.split("validation"),
                      metadata=fit_metadata(dataset), device=device, threads=threads, progress=progress)


def seed_everything(seed: int) -> None:
    """Seed Python's, numpy's and (when loaded) torch's global generators."""
    random.seed(seed)
    np.random.seed(seed % (2 ** 32))
    if "torch" in sys.modules:
        sys.modules["torch"].manual_seed(seed)


@dataclass
class FitOutcome:
    """A fitted (or loaded) localizer. `state_dir` holds its saved state; `cleanup()` removes
    folders that only this outcome used (a fit made without the cache)."""

    localizer: Localizer
    fit_seconds: float
    cached: bool
    state_dir: Path
    key: str
    _scratch: Path | None = field(default=None, repr=False)

    def cleanup(self) -> None:
        if self._scratch is not None:
            shutil.rmtree(self._scratch, ignore_errors=True)
            self._scratch = None


def _fit_into(folder: Path, spec: LocalizerSpec, config: StrictModel, dataset: Dataset, *,
              registry: Registry, seed: int, threads: int, device: str, progress: bool,
              fit_timeout_s: float | None, key: str) -> float:
    """Fit a fresh localizer and save it into folder/state (work files in folder/work)."""
    (folder / "work").mkdir(parents=True)
    (folder / "state").mkdir()
    from locbench.progress import stderr_is_terminal

    localizer = registry.create(spec, config)
    # A plugin's own progress bar (tqdm in a training loop) writes endless lines into a CI log:
    # it is on only on a terminal; the runner reports the fit's start and end either way.
    context = build_fit_context(dataset, folder / "work", seed=seed, device=device, threads=threads,
                                progress=progress and stderr_is_terminal())
    seed_everything(seed)
    start = time.perf_counter()
    with Deadline(fit_timeout_s, "fit()", "fit_timeout_s"):
        localizer.fit(dataset.split("map"), context)
    fit_seconds = time.perf_counter() - start
    localizer.save(folder / "state")
    write_json(folder / "fit.json", {"localizer": spec.name, "key": key, "fit_seconds": fit_seconds,
                                     "config": json.loads(config.model_dump_json()), "seed": seed,
                                     "created": datetime.now(timezone.utc).isoformat(timespec="seconds")})
    return fit_seconds


def _load(spec: LocalizerSpec, config: StrictModel, registry: Registry, state_dir: Path) -> Localizer:
    localizer = registry.create(spec, config)
    localizer.load(state_dir)
    return localizer


def fit_method(spec: LocalizerSpec, config: StrictModel, dataset: Dataset, *, registry: Registry,
               seed: int = 0, threads: int = 1, device: str = "auto", cache_dir: Path | None = None,
               use_cache: bool = True, progress: bool = True, fit_timeout_s: float | None = None,
               selector: str | None = None, dataset_options: dict | None = None,
               content_hashes: ContentHashStore | None = None) -> FitOutcome:
    """Fit a localizer on the dataset's map split, or load it from the fit cache.

    The localizer evaluated is always a fresh instance loaded from the saved state, so a first run
    and a cached rerun measure the same thing. With use_cache=False (or no cache_dir) the fit lives
    in a temporary folder that `FitOutcome.cleanup()` removes. `content_hashes`: the run's store,
    so the data is hashed once per run rather than once per fit."""
    closure = registry.closure(spec, config)
    selector = selector or dataset.name
    kind = selector.partition(":")[0]
    dataset_spec = registry.datasets.get(kind)
    store = content_hashes or ContentHashStore(cache_dir if use_cache else None)
    key = fit_key(closure, data_fingerprint(dataset, store),
                  dataset_descriptor(selector, dict(dataset_options or {}), dataset_spec), seed)
    options = dict(registry=registry, seed=seed, threads=threads, device=device, progress=progress,
                   fit_timeout_s=fit_timeout_s, key=key)

    if not use_cache or cache_dir is None:
        scratch = Path(tempfile.mkdtemp(prefix=f"locbench-fit-{spec.name}-"))
        try:
            fit_seconds = _fit_into(scratch / "fit", spec, config, dataset, **options)
            localizer = _load(spec, config, registry, scratch / "fit" / "state")
        except BaseException:
            shutil.rmtree(scratch, ignore_errors=True)
            raise
        return FitOutcome(localizer, fit_seconds, False, scratch / "fit" / "state", key, scratch)

    cache = FitCache(cache_dir)
    entry = cache.entry_path(spec.name, key)
    with cache.locked(spec.name, key):
        cached = cache.is_complete(entry)
        if cached:
            try:
                fit_seconds = float(json.loads((entry / "fit.json").read_text()).get("fit_seconds", 0.0))
            except (OSError, ValueError) as exc:
                raise LocalizerError(f"{entry / 'fit.json'}: unreadable fit record ({exc}); "
                                     f"remove the entry or run with --no-cache") from exc
        else:
            tmp = cache.temp_path(spec.name, key)
            shutil.rmtree(tmp, ignore_errors=True)
            try:
                fit_seconds = _fit_into(tmp, spec, config, dataset, **options)
                shutil.rmtree(entry, ignore_errors=True)  # an incomplete leftover
                tmp.rename(entry)
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
        cache.touch(entry)
    return FitOutcome(_load(spec, config, registry, entry / "state"), fit_seconds, cached, entry / "state", key)
