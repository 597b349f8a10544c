"""The O(1)-vs-O(n) study: fit each method on maps of growing size, time a fixed set of query
scans and read storage_bytes at each size, then fit how both grow with the map.

Maps of size n are the first n frames of the dataset's map split (nested prefixes, so each larger
map contains the smaller ones). When the map split is too small, it is extended with tiled copies
of itself: the same scans (plus 1 cm of seeded point noise, so copies are not byte-identical)
with the poses shifted by a multiple of the map's extent, i.e. the same town rebuilt next door.
scale.json records which frames came from the dataset and which from tiles ("map_source").
For the simulated town, ask the dataset for more traversals instead
(`--dataset-option traversals=40`): it generates real additional drives through the same town.

Latency at a size = median over `repeats` passes over the same `queries` scans (each localize()
call timed on its own, after one untimed warm-up pass). All sizes of a method are fitted first and
then timed round-robin (pass 1 at every size, pass 2 at every size, ...), so load from other
processes falls on every size alike. Growth is judged by the slope s of a
least-squares line through (log n, log y) and an affine fit y = a + b n:
    s >= 1.25                              superlinear
    0.75 <= s < 1.25                       O(n)
    s < 0.75, and the affine fit has b > 0, fits better than y = a + b ln n, and either has
    R^2 >= 0.8 and grows by at least 20 % over the measured range, or has R^2 >= 0.999 and
    grows by at least 1 % (exact linear growth on a large fixed cost: storage is deterministic)
                                           O(n) + constant  (linear growth on a fixed cost, e.g.
                                           network weights plus a descriptor database)
    otherwise, when s - 2 SE(s) < 0.1 (growth not distinguishable from flat; SE is the slope's
    standard error, so noisy latencies are not called growth)
                                           O(1)
    0.35 <= s < 0.75                       sublinear
    0.1 <= s < 0.35                        O(log n)
These name what was measured over the range of sizes given, not an asymptotic proof.
"""

from __future__ import annotations

import json
import math
import tempfile
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

import numpy as np

from locbench.errors import ConfigError, LocalizerError
from locbench.registry import Registry
from locbench.runner.fitting import build_fit_context
from locbench.types import Dataset, PointCloud, Sequence, split_loaded

SCALE_VERSION = 1
DEFAULT_SIZES = (250, 500, 1000, 2000)
SLOPE_O1, SLOPE_LOG, SLOPE_SUBLINEAR, SLOPE_SUPERLINEAR = 0.1, 0.35, 0.75, 1.25
AFFINE_MIN_GROWTH = 0.2
AFFINE_MIN_R2 = 0.8
EXACT_LINEAR_R2, EXACT_LINEAR_MIN_GROWTH = 0.999, 0.01
TILE_POINT_NOISE_M = 0.01


# ---------------------------------------------------------------------------------------------
# growth classification

def classify_growth(sizes: list[float], values: list[float]) -> dict[str, Any]:
    """Log-log slope, affine fit and the complexity verdict (rules in the module docstring)."""
    n = np.asarray(sizes, float)
    y = np.asarray(values, float)
    keep = np.isfinite(y) & (y > 0) & (n > 0)
    n, y = n[keep], y[keep]
    if len(n) < 2 or np.ptp(n) == 0:
        return {"slope": None, "complexity": "unknown", "points": int(len(n)),
                "note": "need at least two map sizes with positive values"}
    log_n, log_y = np.log(n), np.log(y)
    slope, intercept = (float(v) for v in np.polyfit(log_n, log_y, 1))
    stderr = 0.0
    if len(n) > 2:
        residual = log_y - (intercept + slope * log_n)
        stderr = float(np.sqrt(np.sum(residual ** 2) / (len(n) - 2) / np.sum((log_n - log_n.mean()) ** 2)))
    b, a = np.polyfit(n, y, 1)
    b_log, a_log = np.polyfit(log_n, y, 1)
    rss_linear = float(np.sum((y - (a + b * n)) ** 2))
    rss_log = float(np.sum((y - (a_log + b_log * log_n)) ** 2))
    total = float(np.sum((y - y.mean()) ** 2))
    r2_linear = 1.0 - rss_linear / total if total > 0 else 1.0
    y_low = max(a + b * n.min(), 1e-300)
    growth = float(b * (n.max() - n.min()) / y_low)
    if slope >= SLOPE_SUPERLINEAR:
        complexity = "superlinear"
    elif slope >= SLOPE_SUBLINEAR:
        complexity = "O(n)"
    elif (b > 0 and len(n) >= 3 and rss_linear < rss_log
          and ((r2_linear >= AFFINE_MIN_R2 and growth >= AFFINE_MIN_GROWTH)
               or (r2_linear >= EXACT_LINEAR_R2 and growth >= EXACT_LINEAR_MIN_GROWTH))):
        complexity = "O(n) + constant"
    elif slope - 2 * stderr < SLOPE_O1:
        complexity = "O(1)"
    elif slope >= SLOPE_LOG:
        complexity = "sublinear"
    elif slope >= SLOPE_O1:
        complexity = "O(log n)"
    else:
        complexity = "O(1)"
    return {"slope": slope, "slope_stderr": stderr, "complexity": complexity, "points": int(len(n)),
            "affine": {"intercept": float(a), "per_1000_frames": float(b * 1000), "r2": r2_linear},
            "growth_over_range": growth}


# ---------------------------------------------------------------------------------------------
# maps of growing size

def _tiled(seq: Sequence, copy: int, offset_xy: np.ndarray, seed: int) -> Sequence:
    """A copy of `seq` moved by copy * offset_xy, with seeded 1 cm point noise per copy."""
    shift = np.eye(4)
    shift[:2, 3] = copy * offset_xy
    poses = shift @ seq.frame_poses
    loader, indices = seq.load_points, seq.indices

    def load(i: int, _loader=loader, _indices=indices, _copy=copy) -> np.ndarray:
        points = np.array(split_loaded(_loader(int(_indices[i])))[0], dtype=np.float32, copy=True)
        rng = np.random.default_rng([seed, _copy, i])
        points[:, :3] += rng.normal(0.0, TILE_POINT_NOISE_M, size=(len(points), 3)).astype(np.float32)
        return points

    return Sequence(f"{seq.name}~tile{copy}", poses, seq.frame_timestamps, load,
                    {**seq.metadata, "tiled_copy": copy})


def map_of_size(dataset: Dataset, size: int, *, seed: int = 0) -> tuple[list[Sequence], dict[str, int]]:
    """The first `size` map frames (extended by tiled copies when the map split is smaller).

    Returns the sequences and {"dataset_frames": ..., "tiled_frames": ...}."""
    base = [s for s in dataset.split("map") if len(s)]
    if not base or any(s.poses is None for s in base):
        raise ConfigError(f"dataset {dataset.name!r}: the scaling study needs map sequences with poses")
    available = sum(len(s) for s in base)
    xy = np.concatenate([s.frame_poses[:, :2, 3] for s in base])
    extent = np.ptp(xy, axis=0)
    offset = np.array([max(float(extent[0]), 1.0) + 100.0, 0.0])
    out: list[Sequence] = []
    remaining, copy = size, 0
    while remaining > 0:
        for seq in base:
            if remaining <= 0:
                break
            source = seq if copy == 0 else _tiled(seq, copy, offset, seed)
            take = min(len(source), remaining)
            out.append(source if take == len(source) else source.subset(np.arange(take)))
            remaining -= take
        copy += 1
    return out, {"dataset_frames": min(size, available), "tiled_frames": max(0, size - available)}


def query_scans(dataset: Dataset, count: int) -> tuple[list[PointCloud], Sequence]:
    """`count` scans spread evenly over the query split (falls back to validation, then map)."""
    sequences = dataset.split("query") or dataset.split("validation") or dataset.split("map")
    seq = max(sequences, key=len)
    picks = np.unique(np.linspace(0, len(seq) - 1, num=min(count, len(seq))).round().astype(int))
    return [seq[int(i)].cloud for i in picks], seq


# ---------------------------------------------------------------------------------------------
# the study

@dataclass
class ScaleOptions:
    sizes: tuple[int, ...] = DEFAULT_SIZES
    queries: int = 10
    repeats: int = 3
    seed: int = 0
    threads: int | None = None


def _time_pass(localizer, clouds: list[PointCloud], sequence: Sequence,
               clock: Callable[[], float]) -> tuple[list[float], int]:
    """One pass over the query scans: per-call latencies (ms) and the number of failed calls."""
    latencies, failures = [], 0
    localizer.reset(sequence)
    for cloud in clouds:
        start = clock()
        try:
            localizer.localize(cloud)
        except LocalizerError:
            failures += 1
        latencies.append((clock() - start) * 1000.0)
    return latencies, failures


def run_scaling_study(dataset: Dataset, methods: list[str], registry: Registry, *,
                      options: ScaleOptions | None = None, method_configs: dict[str, dict] | None = None,
                      work_dir: Path | None = None, clock: Callable[[], float] = time.perf_counter,
                      echo: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Fit every method at every map size; returns the scale.json content.

    A method that fails at a size is recorded with its error and the study goes on."""
    options = options or ScaleOptions()
    sizes = sorted({int(s) for s in options.sizes})
    if not sizes or sizes[0] < 1:
        raise ConfigError(f"scale: map sizes must be positive integers, got {list(options.sizes)}")
    specs = {name: registry.localizer(name) for name in methods}  # unknown names fail first
    configs = {name: spec.make_config(dict((method_configs or {}).get(name, {})),
                                      where=f"scale: config of method {name!r}")
               for name, spec in specs.items()}
    say = echo or (lambda _msg: None)
    clouds, query_seq = query_scans(dataset, options.queries)
    from locbench.runner.calibration import calibration_workload

    result: dict[str, Any] = {
        "scale_version": SCALE_VERSION, "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "dataset": dataset.name, "sizes": sizes, "queries": len(clouds), "query_sequence": query_seq.name,
        "repeats": options.repeats, "calibration": calibration_workload(), "map_source": {}, "methods": {},
        "rules": {"slope_o1": SLOPE_O1, "slope_log": SLOPE_LOG, "slope_sublinear": SLOPE_SUBLINEAR,
                  "slope_superlinear": SLOPE_SUPERLINEAR, "affine_min_growth": AFFINE_MIN_GROWTH,
                  "affine_min_r2": AFFINE_MIN_R2, "exact_linear_r2": EXACT_LINEAR_R2,
                  "exact_linear_min_growth": EXACT_LINEAR_MIN_GROWTH},
    }
    maps = {}
    for size in sizes:
        maps[size], source = map_of_size(dataset, size, seed=options.seed)
        result["map_source"][str(size)] = source
    scratch = tempfile.TemporaryDirectory(prefix="locbench-scale-") if work_dir is None else None
    root = Path(scratch.name) if scratch else Path(work_dir)
    try:
        for name, spec in specs.items():
            entry: dict[str, Any] = {"points": []}
            fitted: dict[int, Any] = {}
            for size in sizes:
                point: dict[str, Any] = {"map_frames": size}
                try:
                    localizer = registry.create(spec, configs[name].model_copy(deep=True))
                    entry["sequential"] = bool(getattr(localizer, "sequential", False))
                    fit_dir = root / name / str(size)
                    fit_dir.mkdir(parents=True, exist_ok=True)
                    context = build_fit_context(dataset, fit_dir, seed=options.seed, threads=options.threads,
                                                progress=False)
                    start = time.perf_counter()
                    localizer.fit(maps[size], context)
                    point["fit_seconds"] = time.perf_counter() - start
                    point["storage_bytes"] = int(localizer.storage_bytes())
                    _time_pass(localizer, clouds, query_seq, clock)  # untimed warm-up
                    fitted[size] = localizer
                    point["status"] = "ok"
                except Exception as exc:  # one failing size must not lose the others
                    point.update(status="failed", error=f"{type(exc).__name__}: {exc}")
                    say(f"{name} @ {size} map frames: FAILED ({type(exc).__name__}: {exc})")
                entry["points"].append(point)
            # Timed passes go round-robin over the sizes, so a burst of load from other processes
            # falls on every size alike instead of bending the curve.
            samples: dict[int, list[float]] = {size: [] for size in fitted}
            failures = {size: 0 for size in fitted}
            for _ in range(options.repeats):
                for size, localizer in list(fitted.items()):
                    try:
                        latencies, failed = _time_pass(localizer, clouds, query_seq, clock)
                    except Exception as exc:
                        point = next(p for p in entry["points"] if p["map_frames"] == size)
                        point.update(status="failed", error=f"{type(exc).__name__}: {exc}")
                        del fitted[size]
                        continue
                    samples[size].extend(latencies)
                    failures[size] += failed
            for point in entry["points"]:
                size = point["map_frames"]
                if point["status"] == "ok" and samples.get(size):
                    point.update(latency_ms_median=float(np.median(samples[size])),
                                 latency_ms_p90=float(np.percentile(samples[size], 90)),
                                 failed_queries=failures[size])
                    say(f"{name} @ {size} map frames: {point['latency_ms_median']:.2f} ms median, "
                        f"{point['storage_bytes']:,} bytes, fit {point['fit_seconds']:.1f} s")
            fitted.clear()
            ok = [p for p in entry["points"] if p["status"] == "ok"]
            entry["latency"] = classify_growth([p["map_frames"] for p in ok], [p["latency_ms_median"] for p in ok])
            entry["storage"] = classify_growth([p["map_frames"] for p in ok], [p["storage_bytes"] for p in ok])
            result["methods"][name] = entry
    finally:
        if scratch is not None:
            scratch.cleanup()
    return result


def scale_markdown(result: dict[str, Any]) -> str:
    """A short Markdown summary of a scale.json result."""
    lines = [f"## Scaling with map size ({result.get('dataset', '?')})", "",
             f"Map sizes {', '.join(map(str, result['sizes']))} frames; latency = median over "
             f"{result['repeats']} passes over {result['queries']} query scans.", ""]
    tiled = {k: v["tiled_frames"] for k, v in result.get("map_source", {}).items() if v.get("tiled_frames")}
    if tiled:
        lines += [f"_Maps larger than the dataset's map split were extended with tiled copies "
                  f"(tiled frames per size: {tiled})._", ""]
    lines += ["| Method | Latency slope | Latency | Storage slope | Storage | Latency at sizes (ms) | Storage at sizes |",
              "|:---|---:|:---|---:|:---|:---|:---|"]
    from locbench.reports.tables import format_bytes

    for name, entry in result["methods"].items():
        lat, sto = entry["latency"], entry["storage"]
        ok = [p for p in entry["points"] if p["status"] == "ok"]
        lat_values = ", ".join(f"{p['latency_ms_median']:.2f}" for p in ok) or "–"
        sto_values = ", ".join(format_bytes(p["storage_bytes"]) for p in ok) or "–"
        def fmt(fit):
            if fit.get("slope") is None:
                return "–"
            return f"{fit['slope']:.2f} ± {fit.get('slope_stderr', 0.0):.2f}"

        lines.append(f"| {name} | {fmt(lat)} | {lat['complexity']} | {fmt(sto)} | "
                     f"{sto['complexity']} | {lat_values} | {sto_values} |")
        failed = [p for p in entry["points"] if p["status"] != "ok"]
        for p in failed:
            lines.append(f"| {name} @ {p['map_frames']} | | failed: {p.get('error', '')[:100]} | | | | |")
    lines += ["", "_Slope s of log y on log n: < 0.1 O(1), < 0.35 O(log n), < 0.75 sublinear, < 1.25 O(n), "
              "else superlinear; 'O(n) + constant' when an affine fit beats a logarithmic one and either "
              "grows by at least 20 % over the range with R² >= 0.8 or by at least 1 % with R² >= 0.999; O(1) as well when s - 2 SE(s) < 0.1 (growth not "
              "distinguishable from noise)._"]
    return "\n".join(lines) + "\n"


def write_scale_outputs(result: dict[str, Any], out_dir: str | Path, *, with_plot: bool = True) -> dict[str, Path]:
    """Write scale.json, scale.md and scale.png into out_dir; returns name -> path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "scale.json", "markdown": out / "scale.md"}
    paths["json"].write_text(json.dumps(result, indent=2, default=_json_default) + "\n")
    paths["markdown"].write_text(scale_markdown(result))
    if with_plot:
        from locbench.reports.plots import plot_scaling

        paths["plot"] = plot_scaling(result, out / "scale.png")
    return paths


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
