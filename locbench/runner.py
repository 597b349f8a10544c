"""The runner: fit each method once (cached), localize every query frame under the same clock,
and write results as they are produced.

For each method x query sequence:
  fit once per (method config, map + validation data, code version), cached on disk by that key;
  reset(sequence); localize frame by frame, each call timed with perf_counter (warm-up calls on the
  first frames are made beforehand and not recorded); a frame that raises, times out or returns an
  invalid pose is recorded as failed and the run goes on; a method that fails as a whole is
  recorded with its traceback and the other methods still run.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import logging
import os
import platform
import shutil
import signal
import subprocess
import sys
import time
import traceback
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field

import locbench
from locbench.config import StrictModel, build_config, dump_yaml, load_yaml, merge
from locbench.errors import ConfigError, FrameTimeoutError, LocbenchError, ResultsError
from locbench.metrics import DEFAULT_RECALL_THRESHOLDS, place_recognition_recall, sequence_stats
from locbench.protocols import FitContext, Localizer
from locbench.registry import DatasetOptions, LocalizerSpec, Registry
from locbench.results import FrameRecord, RunFolder, atomic_write_text, write_json
from locbench.types import Dataset, PointCloud, Pose, Sequence, pose_problem

log = logging.getLogger("locbench.runner")


# ------------------------------------------------------------------------------------------
# Configuration
# ------------------------------------------------------------------------------------------
class MethodEntry(StrictModel):
    """One column of the comparison: a registered localizer under a name, with config overrides."""

    name: str
    localizer: str | None = None  # registered localizer; defaults to `name`
    config: dict[str, Any] = Field(default_factory=dict)
    config_file: str | None = None  # YAML with overrides, applied before `config`

    @property
    def localizer_name(self) -> str:
        return self.localizer or self.name


class SplitOverrides(StrictModel):
    map: list[str] | None = None
    validation: list[str] | None = None
    query: list[str] | None = None
    query_every: int | None = Field(default=None, ge=2)


class RunConfig(StrictModel):
    """A benchmark run. YAML files under configs/ (default.yaml, experiments/*.yaml) use this shape."""

    name: str | None = None
    dataset: str = "synthetic-town"  # NAME, or KIND:PATH for a loader
    size: Literal["quick", "default"] = "default"
    dataset_options: dict[str, Any] = Field(default_factory=dict)
    splits: SplitOverrides = Field(default_factory=SplitOverrides)
    methods: list[str | MethodEntry] = Field(default_factory=lambda: ["mean-pose"])
    seed: int = 0
    threads: int | None = Field(default=None, ge=1)  # None: all cores
    device: str = "auto"
    warmup_frames: int = Field(default=2, ge=0)
    max_query_frames: int | None = Field(default=None, ge=1)  # per sequence; None: all
    frame_timeout_s: float | None = Field(default=120.0, gt=0)
    recall_thresholds: list[tuple[float, float]] = Field(default_factory=lambda: list(DEFAULT_RECALL_THRESHOLDS))
    rpe_distances_m: list[float] | None = None  # None: 10/50/100 m outdoors, 0.5/1/2 m indoors
    align: Literal["none", "se3"] = "none"  # SE(3) Umeyama alignment, for odometry-only comparisons
    cache_dir: str | None = None  # root of fits/ and sim/ caches; default $LOCBENCH_CACHE_DIR or ~/.cache/locbench
    use_fit_cache: bool = True
    isolate: bool = False  # run each method in its own process (crash- and hang-proof; exact peak memory)
    reports: bool = True

    def method_entries(self) -> list[MethodEntry]:
        entries = [MethodEntry(name=m) if isinstance(m, str) else m for m in self.methods]
        names = [e.name for e in entries]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ConfigError(f"run config: method names must be unique, repeated: {', '.join(dupes)}")
        return entries


def resolve_method(entry: MethodEntry, registry: Registry) -> tuple[LocalizerSpec, StrictModel]:
    """The registered localizer of a method entry and its validated config: the model's defaults,
    then `config_file`, then `config` overrides."""
    spec = registry.localizer(entry.localizer_name)
    values = load_yaml(entry.config_file) if entry.config_file else {}
    return spec, spec.make_config(merge(values, entry.config), where=f"config of method {entry.name!r}")


def load_run_config(path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> RunConfig:
    values: dict[str, Any] = load_yaml(path) if path else {}
    values = merge(values, overrides or {})
    return build_config(RunConfig, values, where=str(path) if path else "run config")


def cache_root(config: RunConfig | None = None) -> Path:
    if config is not None and config.cache_dir:
        return Path(config.cache_dir).expanduser()
    env = os.environ.get("LOCBENCH_CACHE_DIR")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "locbench"


# ------------------------------------------------------------------------------------------
# Environment: threads, memory, manifest
# ------------------------------------------------------------------------------------------
def apply_threads(threads: int | None) -> int:
    """Fix the thread count of numeric libraries; returns the count in force."""
    n = threads or os.cpu_count() or 1
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, str(n)) if threads is None else os.environ.__setitem__(var, str(n))
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(n)
    return n


def reset_peak_rss() -> bool:
    """Reset the kernel's peak-RSS mark of this process (Linux); False where unsupported."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def peak_rss_bytes() -> int:
    """Peak resident memory of this process since the last reset (bytes)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    import resource

    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def git_sha() -> str | None:
    here = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        if out.returncode == 0:
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                                   capture_output=True, text=True, timeout=5).stdout.strip()
            return out.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return None


def _version(dist: str) -> str | None:
    import importlib.metadata

    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def build_manifest(config: RunConfig, threads: int, plugins: list | None = None) -> dict:
    versions = {name: _version(dist) for name, dist in (
        ("locbench", "locbench"), ("numpy", "numpy"), ("torch", "torch"), ("open3d", "open3d-cpu"),
        ("kiss-icp", "kiss-icp"), ("gtsam", "gtsam"), ("small_gicp", "small-gicp"), ("scipy", "scipy"),
        ("scikit-learn", "scikit-learn"), ("pluggy", "pluggy"))}
    if versions["open3d"] is None:
        versions["open3d"] = _version("open3d")
    manifest = {
        "locbench_version": locbench.__version__,
        "git_sha": git_sha(),
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": cpu_name(),
        "cpu_count": os.cpu_count(),
        "threads": threads,
        "seed": config.seed,
        "versions": versions,
        "plugins": [{"name": p.name, "source": p.source, "distribution": p.distribution, "version": p.version,
                     "localizers": p.localizers} for p in (plugins or [])],
    }
    try:
        from locbench.reports.calibration import calibration_workload

        manifest["calibration"] = calibration_workload()
    except ImportError:
        pass
    return manifest


# ------------------------------------------------------------------------------------------
# Fit cache
# ------------------------------------------------------------------------------------------
def _package_source_hash(module_name: str) -> str:
    """Hash of the .py files of the top-level package of `module_name` (its code version)."""
    top = module_name.split(".")[0]
    h = hashlib.sha256(top.encode())
    try:
        module = importlib.import_module(top)
    except ImportError:
        return h.hexdigest()[:12]
    paths = getattr(module, "__path__", None)
    files = sorted(p for base in (paths or []) for p in Path(base).rglob("*.py")) if paths else \
        [Path(module.__file__)] if getattr(module, "__file__", None) else []
    for p in files:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def code_version(spec: LocalizerSpec) -> str:
    """locbench's version plus a hash of the plugin's code and of any packages it names."""
    modules = [getattr(spec.factory, "__module__", spec.plugin), *spec.code_packages]
    return locbench.__version__ + "+" + "-".join(_package_source_hash(m) for m in modules)


def fit_key(spec: LocalizerSpec, config: StrictModel, dataset: Dataset, seed: int) -> str:
    payload = {
        "localizer": spec.name,
        "config": json.loads(config.model_dump_json()),
        "data": dataset.fingerprint(("map", "validation")),
        "code": code_version(spec),
        "seed": seed,
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:20]


@dataclass
class FitOutcome:
    localizer: Localizer
    fit_seconds: float
    cached: bool
    state_dir: Path
    key: str


def fit_or_load(spec: LocalizerSpec, config: StrictModel, dataset: Dataset, *, seed: int, threads: int,
                device: str, registry: Registry, cache_dir: Path, use_cache: bool = True,
                progress: bool = True) -> FitOutcome:
    """Fit a localizer on the dataset's map split, or load its state from the fit cache.

    The cache entry is written to a temporary folder and renamed when complete, so a killed fit
    never leaves an entry that later loads as complete."""
    key = fit_key(spec, config, dataset, seed)
    entry = cache_dir / "fits" / f"{spec.name}-{key}"
    localizer = spec.create(config)
    if use_cache and (entry / "fit.json").is_file():
        meta = json.loads((entry / "fit.json").read_text())
        localizer.load(entry / "state")
        return FitOutcome(localizer, float(meta.get("fit_seconds", 0.0)), True, entry / "state", key)

    tmp = cache_dir / "fits" / f".tmp-{spec.name}-{key}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "work").mkdir(parents=True)
    (tmp / "state").mkdir()
    context = FitContext(work_dir=tmp / "work", seed=seed, validation=dataset.split("validation"),
                         dataset=dataset, device=device, threads=threads, progress=progress,
                         registry=registry)
    _seed_everything(seed)
    start = time.perf_counter()
    localizer.fit(dataset.split("map"), context)
    fit_seconds = time.perf_counter() - start
    localizer.save(tmp / "state")
    write_json(tmp / "fit.json", {"localizer": spec.name, "key": key, "fit_seconds": fit_seconds,
                                  "config": json.loads(config.model_dump_json()),
                                  "created": datetime.now(timezone.utc).isoformat(timespec="seconds")})
    if use_cache:
        shutil.rmtree(entry, ignore_errors=True)
        entry.parent.mkdir(parents=True, exist_ok=True)
        os.replace(tmp, entry)
        # Evaluate what the cache holds: a fresh instance loaded from the saved state, so a first
        # run and a cached re-run measure the same thing, and nothing points into the temp folder.
        localizer = spec.create(config)
        localizer.load(entry / "state")
        return FitOutcome(localizer, fit_seconds, False, entry / "state", key)
    return FitOutcome(localizer, fit_seconds, False, tmp / "state", key)


def _seed_everything(seed: int) -> None:
    import random

    random.seed(seed)
    np.random.seed(seed % (2 ** 32))
    if "torch" in sys.modules:
        sys.modules["torch"].manual_seed(seed)


# ------------------------------------------------------------------------------------------
# Per-frame execution
# ------------------------------------------------------------------------------------------
class FrameDeadline:
    """Per-frame time limit: raises FrameTimeoutError in the main thread when a localize() call
    runs longer than `seconds`.

    Uses SIGALRM, so it interrupts Python code; native code that never returns to the interpreter
    needs process isolation (`isolate: true`). The handler is installed once per sequence and each
    frame only arms and disarms the timer, outside the timed region. A no-op off the main thread,
    without SIGALRM, or with seconds=None."""

    def __init__(self, seconds: float | None):
        self.seconds = seconds
        self.active = bool(seconds) and hasattr(signal, "setitimer") and threading_is_main()
        self._previous = None

    def _on_alarm(self, signum, frame):
        raise FrameTimeoutError(f"frame exceeded the time limit of {self.seconds:g} s")

    def __enter__(self) -> FrameDeadline:
        if self.active:
            self._previous = signal.signal(signal.SIGALRM, self._on_alarm)
        return self

    def __exit__(self, *exc) -> None:
        if self.active:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._previous)

    def arm(self) -> None:
        if self.active:
            signal.setitimer(signal.ITIMER_REAL, self.seconds)

    def disarm(self) -> None:
        if self.active:
            signal.setitimer(signal.ITIMER_REAL, 0)


def threading_is_main() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def localize_frame(localizer: Localizer, cloud: PointCloud,
                   deadline: FrameDeadline) -> tuple[np.ndarray | None, str, float]:
    """Run one timed localize() call. Returns (4x4 estimate or None, failure reason or '', ms)."""
    pose = None
    try:
        deadline.arm()
        start = time.perf_counter()
        try:
            pose = localizer.localize(cloud)
        finally:
            elapsed = (time.perf_counter() - start) * 1000.0
            deadline.disarm()
    except FrameTimeoutError as exc:
        return None, f"timeout: {exc}", elapsed
    except LocbenchError as exc:
        return None, f"{type(exc).__name__}: {exc}", elapsed
    except Exception as exc:  # a bug in a localizer fails this frame, not the run
        return None, f"crash: {type(exc).__name__}: {exc}", elapsed
    if not isinstance(pose, Pose):
        return None, f"invalid pose: localize returned {type(pose).__name__}, not Pose", elapsed
    problem = pose_problem(pose.matrix)
    if problem:
        return None, f"invalid pose: {problem}", elapsed
    return np.array(pose.matrix), "", elapsed


def _truncate(seq: Sequence, max_frames: int | None) -> Sequence:
    """The first `max_frames` frames, consecutive, so sequential methods (odometry, tracking) see
    the sensor rate they are built for; every method gets the same frames."""
    if max_frames is None or len(seq) <= max_frames:
        return seq
    return seq.subset(np.arange(max_frames))


def run_sequence(localizer: Localizer, sequence: Sequence, *, timeout_s: float | None,
                 progress: bool = False, label: str = "", on_frame=None) -> tuple[list[FrameRecord], dict[str, Any]]:
    """Localize every frame of one query sequence; never raises for a single frame's failure."""
    localizer.reset(sequence)
    gt = sequence.frame_poses if sequence.poses is not None else None
    iterator = range(len(sequence))
    if progress:
        from locbench.progress import track

        iterator = track(iterator, description=label or sequence.name)
    deadline = FrameDeadline(timeout_s)
    with deadline:
        records = _localize_all(localizer, sequence, iterator, gt, deadline, on_frame)
    try:
        outputs = dict(localizer.sequence_outputs())
    except Exception as exc:
        log.warning("sequence_outputs() of %s failed: %s", label, exc)
        outputs = {}
    return records, outputs


def _localize_all(localizer: Localizer, sequence: Sequence, iterator, gt: np.ndarray | None,
                  deadline: FrameDeadline, on_frame) -> list[FrameRecord]:
    records: list[FrameRecord] = []
    for i in iterator:
        if on_frame is not None:
            on_frame()
        timestamp = float(sequence.frame_timestamps[i])
        frame_index = int(sequence.indices[i])
        try:
            frame = sequence[i]
        except Exception as exc:  # an unreadable scan fails this frame only, even when a reader has a bug
            what = str(exc) if isinstance(exc, LocbenchError) else (
                f"{sequence.source(i)} (sequence {sequence.name!r}, frame {frame_index}): unreadable "
                f"({type(exc).__name__}: {exc})")
            records.append(FrameRecord(frame_index, timestamp, "failed", f"bad input: {what}", float("nan"),
                                       None, gt[i] if gt is not None else None))
            continue
        est, reason, ms = localize_frame(localizer, frame.cloud, deadline)
        try:
            diagnostics = dict(localizer.frame_diagnostics())
        except Exception:  # diagnostics are optional extras; never fail a frame on them
            diagnostics = {}
        candidates = None
        try:
            cands = localizer.last_candidates()
            if cands:
                candidates = np.array([c.pose.matrix[:3, 3] for c in cands], dtype=np.float64)
        except Exception:
            candidates = None
        records.append(FrameRecord(frame_index, timestamp, "ok" if est is not None else "failed", reason, ms,
                                   est, gt[i] if gt is not None else None, diagnostics, candidates))
    return records


def warm_up(localizer: Localizer, sequence: Sequence, frames: int) -> None:
    """Untimed localize() calls on the first frames (JIT, caches, lazy imports); errors ignored."""
    if frames <= 0 or len(sequence) == 0:
        return
    localizer.reset(sequence)
    for i in range(min(frames, len(sequence))):
        try:
            localizer.localize(sequence[i].cloud)
        except Exception:
            pass


# ------------------------------------------------------------------------------------------
# Statistics from stored records
# ------------------------------------------------------------------------------------------
def stats_from_records(records: list[FrameRecord], *, config: RunConfig, environment: str, sequential: bool,
                       map_positions: np.ndarray | None, recall_radius_m: float) -> dict:
    ok = np.array([r.ok and r.est is not None and r.gt is not None for r in records], dtype=bool)
    eye = np.eye(4)
    est = np.array([r.est if r.est is not None else eye for r in records]).reshape(-1, 4, 4)
    gt = np.array([r.gt if r.gt is not None else eye for r in records]).reshape(-1, 4, 4)
    if config.align == "se3" and ok.sum() >= 3:
        from locbench.metrics import umeyama_alignment

        align, _ = umeyama_alignment(est[ok, :3, 3], gt[ok, :3, 3])
        est = align @ est
    rpe = None
    if sequential:
        rpe = config.rpe_distances_m or ([10.0, 50.0, 100.0] if environment == "outdoor" else [0.5, 1.0, 2.0])
    stats = sequence_stats(estimated=est, ground_truth=gt, succeeded=ok,
                           latencies_ms=np.array([r.latency_ms for r in records]),
                           reasons=[r.reason.split(":")[0] for r in records],
                           thresholds=[tuple(t) for t in config.recall_thresholds], rpe_distances_m=rpe)
    if map_positions is not None and any(r.candidates is not None for r in records):
        stats["place_recognition"] = place_recognition_recall(
            [r.candidates if r.ok else None for r in records], gt[:, :3, 3], map_positions, recall_radius_m)
    return stats


def build_results(folder: RunFolder, config: RunConfig, dataset: Dataset, queries: list[Sequence],
                  entries: list[MethodEntry]) -> dict:
    """results.json content, rebuilt from the per-(method, sequence) files of the run folder."""
    environment = dataset.environment
    radius = float(dataset.metadata.get("recall_radius_m", 25.0 if environment == "outdoor" else 1.0))
    map_positions = np.concatenate([s.frame_poses[:, :3, 3] for s in dataset.split("map") if s.poses is not None]
                                   or [np.zeros((0, 3))])
    methods: dict[str, Any] = {}
    for entry in entries:
        record = folder.read_method(entry.name)
        if record is None:
            continue
        sequences: dict[str, Any] = {}
        all_records: list[FrameRecord] = []
        for seq in queries:
            if not folder.has_sequence(entry.name, seq.name):
                continue
            recs = folder.read_sequence(entry.name, seq.name)
            all_records.extend(recs)
            sequences[seq.name] = stats_from_records(recs, config=config, environment=environment,
                                                     sequential=record["sequential"], map_positions=map_positions,
                                                     recall_radius_m=radius)
        summary = stats_from_records(all_records, config=config, environment=environment, sequential=False,
                                     map_positions=map_positions, recall_radius_m=radius)
        if record["sequential"] and sequences:
            summary["rpe"] = _mean_rpe([s.get("rpe") for s in sequences.values()])
        status = record["status"]
        if status == "ok" and len(sequences) < len(queries):
            status = "incomplete"
        methods[entry.name] = {**{k: v for k, v in record.items() if k != "status"}, "status": status,
                               "summary": summary, "sequences": sequences}
    return {
        "name": config.name,
        "created": (folder.root / "manifest.json").is_file()
        and json.loads((folder.root / "manifest.json").read_text()).get("created"),
        "dataset": dataset.name,
        "environment": environment,
        "map_frames": int(sum(len(s) for s in dataset.split("map"))),
        "query_sequences": [s.name for s in queries],
        "alignment": config.align,
        "methods": methods,
    }


def _mean_rpe(per_sequence: list[dict | None]) -> dict:
    out: dict[str, dict[str, float | None]] = {}
    for rpe in per_sequence:
        for key, value in (rpe or {}).items():
            out.setdefault(key, {"translation_pct": [], "rotation_deg_per_m": []})  # type: ignore[dict-item]
            for k in ("translation_pct", "rotation_deg_per_m"):
                if value.get(k) is not None:
                    out[key][k].append(value[k])  # type: ignore[union-attr]
    return {key: {k: (float(np.mean(v)) if v else None) for k, v in vals.items()} for key, vals in out.items()}


# ------------------------------------------------------------------------------------------
# The run
# ------------------------------------------------------------------------------------------
@dataclass
class RunOutcome:
    run_dir: Path
    results: dict


def open_run_dataset(config: RunConfig, registry: Registry, progress: bool = True, *,
                     require_query: bool = True) -> Dataset:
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


def default_run_dir(config: RunConfig, root: Path = Path("runs")) -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    label = config.name or "-".join(e.name for e in config.method_entries())[:60]
    return root / f"{stamp}-{label}"


def run_benchmark(config: RunConfig, *, registry: Registry, out_dir: Path | None = None, resume: bool = False,
                  progress: bool = True, plugins: list | None = None, echo=None) -> RunOutcome:
    """Run every method of `config` on its dataset and write the run folder. Returns the results.

    With resume=True and an existing out_dir, finished (method, sequence) pairs are kept and only
    the rest is computed."""
    say = echo or (lambda msg: log.info(msg))
    entries = config.method_entries()
    resolved = {e.name: resolve_method(e, registry) for e in entries}  # bad names and configs fail first
    threads = apply_threads(config.threads)
    run_dir = Path(out_dir) if out_dir is not None else default_run_dir(config)
    if run_dir.exists() and any(run_dir.iterdir()) and not resume:
        if (run_dir / "results.json").exists() or (run_dir / "config.yaml").exists():
            raise ResultsError(f"{run_dir}: already holds a run; use --resume {run_dir} or another --out")
    run_dir.mkdir(parents=True, exist_ok=True)
    folder = RunFolder(run_dir)
    if resume:
        folder.remove_temporaries()  # left by a process killed between writing and renaming
    atomic_write_text(run_dir / "config.yaml", dump_yaml(json.loads(config.model_dump_json())))
    if not (resume and (run_dir / "manifest.json").is_file()):
        write_json(run_dir / "manifest.json", build_manifest(config, threads, plugins))
    _link_latest(run_dir)

    dataset = open_run_dataset(config, registry, progress)
    queries = [_truncate(s, config.max_query_frames) for s in dataset.split("query")]

    for entry in entries:
        todo = [q for q in queries if not (resume and folder.has_sequence(entry.name, q.name))]
        if not todo:
            say(f"{entry.name}: all sequences done, kept")
            continue
        if config.isolate:
            _run_method_isolated(config, entry, folder, resume=resume, progress=progress, say=say)
        else:
            spec, method_config = resolved[entry.name]
            _run_method(config, entry, spec, method_config, dataset, queries, todo, folder, registry=registry,
                        threads=threads, progress=progress, say=say)
        folder.write_results(build_results(folder, config, dataset, queries, entries))

    results = build_results(folder, config, dataset, queries, entries)
    folder.write_results(results)
    _finish_calibration(run_dir / "manifest.json")
    if config.reports:
        try:
            from locbench.reports import write_reports
        except ImportError:
            write_reports = None
        if write_reports is not None:
            try:
                write_reports(run_dir)
            except Exception as exc:  # a report failure never loses the results
                say(f"reports: FAILED ({type(exc).__name__}: {exc}); results.json is intact")
    return RunOutcome(run_dir, folder.read_results())


def _run_method(config: RunConfig, entry: MethodEntry, spec: LocalizerSpec, method_config: StrictModel,
                dataset: Dataset, queries: list[Sequence], todo: list[Sequence], folder: RunFolder, *,
                registry: Registry, threads: int, progress: bool, say, on_frame=None) -> None:
    """Fit (or load) one method and localize the query sequences in `todo`; record everything.

    Never raises for a failure of the method: it is written to methods/<method>.json."""
    say(f"{entry.name}: fitting on {len(dataset.split('map'))} map sequence(s)")
    reset_peak_rss()
    record = {"localizer": spec.name, "plugin": spec.plugin, "config": json.loads(method_config.model_dump_json()),
              "trains": None, "sequential": spec.sequential, "storage_bytes": None, "fit_seconds": None,
              "fit_cached": None, "peak_rss_bytes": None, "isolated": config.isolate, "error": None}
    try:
        outcome = fit_or_load(spec, method_config, dataset, seed=config.seed, threads=threads,
                              device=config.device, registry=registry, cache_dir=cache_root(config),
                              use_cache=config.use_fit_cache, progress=progress)
        localizer = outcome.localizer
        record.update({"trains": type(localizer).trains,
                       "sequential": bool(type(localizer).sequential if spec.sequential is None else spec.sequential),
                       "storage_bytes": int(localizer.storage_bytes()), "fit_seconds": outcome.fit_seconds,
                       "fit_cached": outcome.cached, "fit_key": outcome.key})
        say(f"{entry.name}: {'loaded from cache' if outcome.cached else 'fitted'} "
            f"({outcome.fit_seconds:.1f} s fit), storage {record['storage_bytes']:,} bytes")
        warm_up(localizer, todo[0], config.warmup_frames)
        for seq in todo:
            records, outputs = run_sequence(localizer, seq, timeout_s=config.frame_timeout_s, progress=progress,
                                            label=f"{entry.name} {seq.name}", on_frame=on_frame)
            extra = {k: v for k, v in outputs.items() if k.endswith("poses")}
            folder.write_sequence(entry.name, seq.name, records, extra)
            say(f"{entry.name} {seq.name}: {len(records)} frames, {sum(not r.ok for r in records)} failed")
            folder.write_method(entry.name, {**record, "status": "running", "peak_rss_bytes": peak_rss_bytes()})
            folder.write_results(build_results(folder, config, dataset, queries, config.method_entries()))
        folder.write_method(entry.name, {**record, "status": "ok", "peak_rss_bytes": peak_rss_bytes()})
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # a failing method is recorded; the others still run
        say(f"{entry.name}: FAILED: {type(exc).__name__}: {exc}")
        folder.write_method(entry.name, {**record, "status": "failed",
                                         "error": "".join(traceback.format_exception(exc)),
                                         "peak_rss_bytes": peak_rss_bytes()})


def _isolated_worker(config_json: str, method: str, run_dir: str, resume: bool, progress: bool,
                     heartbeat: str) -> None:
    """Child-process body of an isolated method: rebuild the registry and dataset, run the method."""
    from locbench.plugins import load_plugins

    _die_with_parent()
    config = RunConfig.model_validate_json(config_json)
    registry = load_plugins().registry
    entry = {e.name: e for e in config.method_entries()}[method]
    spec, method_config = resolve_method(entry, registry)
    threads = apply_threads(config.threads)
    dataset = open_run_dataset(config, registry, progress=False)
    queries = [_truncate(q, config.max_query_frames) for q in dataset.split("query")]
    folder = RunFolder(Path(run_dir))
    todo = [q for q in queries if not (resume and folder.has_sequence(entry.name, q.name))]
    beat = Path(heartbeat)

    def on_frame() -> None:
        beat.touch()

    _run_method(config, entry, spec, method_config, dataset, queries, todo, folder, registry=registry,
                threads=threads, progress=progress, say=lambda msg: print(msg, flush=True), on_frame=on_frame)


def _die_with_parent() -> None:
    """Ask Linux to kill this process when its parent dies (PR_SET_PDEATHSIG), so an isolated
    method never outlives a killed run and races a later --resume. A no-op elsewhere."""
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _run_method_isolated(config: RunConfig, entry: MethodEntry, folder: RunFolder, *, resume: bool,
                         progress: bool, say) -> None:
    """Run one method in a fresh process, so a crash or a hang in native code cannot take the run
    down. A child that dies, or stops making progress for longer than frame_timeout_s while
    localizing, is recorded as failed; sequences it finished are kept."""
    import multiprocessing

    heartbeat = folder.heartbeat_path(entry.name)
    heartbeat.parent.mkdir(parents=True, exist_ok=True)
    heartbeat.unlink(missing_ok=True)
    ctx = multiprocessing.get_context("spawn")
    child = ctx.Process(target=_isolated_worker, name=f"locbench-{entry.name}",
                        args=(config.model_dump_json(), entry.name, str(folder.root), resume, progress,
                              str(heartbeat)))
    child.start()
    killed_for = None
    try:
        while child.is_alive():
            child.join(timeout=0.5)
            if config.frame_timeout_s and heartbeat.exists():
                stale = time.time() - heartbeat.stat().st_mtime
                if stale > config.frame_timeout_s + 5.0:
                    killed_for = f"no progress for {stale:.0f} s (frame_timeout_s {config.frame_timeout_s:g})"
                    child.kill()
                    child.join()
    except KeyboardInterrupt:
        child.kill()
        child.join()
        raise
    finally:
        heartbeat.unlink(missing_ok=True)
    if child.exitcode == 0 and killed_for is None:
        return
    if killed_for is None:
        code = child.exitcode
        killed_for = (f"process died with signal {signal.Signals(-code).name}" if code is not None and code < 0
                      else f"process exited with code {code}")
    say(f"{entry.name}: FAILED: {killed_for}")
    previous = folder.read_method(entry.name) or {"localizer": entry.localizer_name, "sequential": False,
                                                  "storage_bytes": None, "fit_seconds": None,
                                                  "peak_rss_bytes": None, "trains": None}
    folder.write_method(entry.name, {**previous, "status": "failed", "isolated": True,
                                     "error": f"isolated process: {killed_for}"})


def _finish_calibration(manifest_path: Path) -> None:
    """Time the calibration workload again at the end, so latency gates see load during the run."""
    try:
        from locbench.reports.calibration import finish_calibration
    except ImportError:
        return
    manifest = json.loads(manifest_path.read_text())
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
    return fit_or_load(spec, method_config, dataset, seed=config.seed, threads=threads, device=config.device,
                       registry=registry, cache_dir=cache_root(config), use_cache=config.use_fit_cache,
                       progress=progress)
