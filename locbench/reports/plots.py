"""Plots of a run and of a scaling study (matplotlib, Agg backend; imported only inside functions).

- `plot_trajectories`: top view (x-y) of ground truth and each method's estimates per query
  sequence, as in the paper's figures; failed frames are left out of a method's line.
- `plot_error_cdfs`: cumulative distribution of translation and rotation error per method over
  all query frames; failed frames count as infinite error, so a curve tops out below 1.
- `plot_error_along_route`: per query sequence, one top-view panel per method with the estimated
  positions coloured by translation error (as `evo_ape --plot_mode xy` colours the trajectory).
- `plot_error_over_frames`: per query sequence, translation error against frame index per method
  (log scale; failed frames marked on the axis).
- `plot_pareto`: every method of a run by median latency (x) and error (y), marker area by
  storage; the Pareto front (no other method is both faster and more accurate) is joined.
- `plot_scaling`: query latency and storage against map size (log-log) from a scale.json result.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from locbench.posefiles import read_kitti_poses
from locbench.results import RunResults, read_frames, safe_name, stat

MAX_POINTS_PER_LINE = 5000  # thin long trajectories so the PNGs stay small


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _thin(xy: np.ndarray) -> np.ndarray:
    step = max(1, len(xy) // MAX_POINTS_PER_LINE)
    return xy[::step]


def _frames_or_none(run: RunResults, method: str, sequence: str) -> dict | None:
    path = run.frames_path(method, sequence)
    return read_frames(path) if path.exists() else None


def _estimated_xy(run: RunResults, method: str, sequence: str) -> np.ndarray | None:
    """x, y of successfully localized frames (CSV first, KITTI pose file as a fallback)."""
    frames = _frames_or_none(run, method, sequence)
    if frames is not None and "tx" in frames and "ty" in frames:
        ok = np.ones(len(frames["tx"]), bool)
        if "status" in frames:
            ok = frames["status"] == "ok"
        xy = np.stack([frames["tx"], frames["ty"]], axis=1)[ok]
        return xy[np.isfinite(xy).all(axis=1)]
    poses_path = run.poses_path(method, sequence)
    if poses_path.exists():
        return read_kitti_poses(poses_path)[:, :2, 3]
    return None


def _ground_truth_xy(run: RunResults, sequence: str) -> np.ndarray | None:
    gt_path = run.poses_path("groundtruth", sequence, "kitti")
    if gt_path.exists():
        return read_kitti_poses(gt_path)[:, :2, 3]
    for method in run.methods:
        frames = _frames_or_none(run, method, sequence)
        if frames is not None and "gt_tx" in frames:
            xy = np.stack([frames["gt_tx"], frames["gt_ty"]], axis=1)
            return xy[np.isfinite(xy).all(axis=1)]
    return None


def plot_trajectories(run: RunResults, out_dir: str | Path) -> dict[str, Path]:
    """One PNG per query sequence: ground truth vs each method (top view). Returns name -> path."""
    plt = _pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    for sequence in run.sequence_names:
        gt = _ground_truth_xy(run, sequence)
        lines = {m: _estimated_xy(run, m, sequence) for m in run.methods if run.methods[m].ok}
        lines = {m: xy for m, xy in lines.items() if xy is not None and len(xy)}
        if gt is None and not lines:
            continue
        fig, ax = plt.subplots(figsize=(6.4, 5.2), dpi=100)
        if gt is not None and len(gt):
            g = _thin(gt)
            ax.plot(g[:, 0], g[:, 1], color="0.3", linewidth=1.5, label="ground truth", zorder=2)
        for method, xy in lines.items():
            e = _thin(xy)
            style = "-" if run.methods[method].sequential else "o"
            ax.plot(e[:, 0], e[:, 1], style, markersize=3.5, linewidth=1.2, alpha=0.8, label=method, zorder=3)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"{sequence}: top view")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
        written[f"trajectory_{safe_name(sequence)}"] = _save(fig, out / f"trajectory_{safe_name(sequence)}.png")
    return written


def _sequence_errors(run: RunResults, method: str, sequence: str) -> dict | None:
    """frame (K,), ok (K,), translation error (K,, NaN where failed), x, y (K,) of one sequence."""
    frames = _frames_or_none(run, method, sequence)
    if frames is None or "translation_error_m" not in frames:
        return None
    t = frames["translation_error_m"]
    ok = (frames["status"] == "ok") if "status" in frames else np.isfinite(t)
    ok = ok & np.isfinite(t)
    index = frames["frame"] if "frame" in frames else np.arange(len(t))
    return {"frame": index, "ok": ok, "t": t, "x": frames.get("tx", np.full(len(t), np.nan)),
            "y": frames.get("ty", np.full(len(t), np.nan))}


def plot_error_along_route(run: RunResults, out_dir: str | Path) -> dict[str, Path]:
    """One PNG per query sequence: a top-view panel per method, estimates coloured by translation
    error (m, one colour scale for all panels), ground truth in grey. Returns name -> path."""
    plt = _pyplot()
    from matplotlib.colors import LogNorm

    out = Path(out_dir)
    written: dict[str, Path] = {}
    for sequence in run.sequence_names:
        panels = {m: _sequence_errors(run, m, sequence) for m in run.methods if run.methods[m].ok}
        panels = {m: p for m, p in panels.items() if p is not None and p["ok"].any()}
        if not panels:
            continue
        errors = np.concatenate([p["t"][p["ok"]] for p in panels.values()])
        norm = LogNorm(vmin=max(float(errors.min()), 1e-3), vmax=max(float(errors.max()), 2e-3))
        gt = _ground_truth_xy(run, sequence)
        fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels) + 1, 4.2), dpi=100, squeeze=False)
        scatter = None
        for ax, (method, p) in zip(axes[0], panels.items()):
            if gt is not None and len(gt):
                g = _thin(gt)
                ax.plot(g[:, 0], g[:, 1], color="0.75", linewidth=1.0, zorder=1)
            ok = p["ok"]
            scatter = ax.scatter(p["x"][ok], p["y"][ok], c=np.maximum(p["t"][ok], 1e-3), s=9, cmap="viridis",
                                 norm=norm, zorder=2)
            ax.set_title(f"{method}", fontsize=9)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("x (m)")
            ax.grid(True, alpha=0.3)
        axes[0][0].set_ylabel("y (m)")
        fig.colorbar(scatter, ax=list(axes[0]), label="translation error (m)", shrink=0.9)
        fig.suptitle(f"{sequence}: error along the route")
        name = f"error_route_{safe_name(sequence)}"
        written[name] = _save(fig, out / f"{name}.png", tight=False)
    return written


def plot_error_over_frames(run: RunResults, out_dir: str | Path) -> dict[str, Path]:
    """One PNG per query sequence: translation error (m, log scale) against frame index, one line
    per method; failed frames are marked with an x at the bottom. Returns name -> path."""
    plt = _pyplot()
    out = Path(out_dir)
    written: dict[str, Path] = {}
    for sequence in run.sequence_names:
        lines = {m: _sequence_errors(run, m, sequence) for m in run.methods if run.methods[m].ok}
        lines = {m: p for m, p in lines.items() if p is not None and len(p["t"])}
        if not lines:
            continue
        fig, ax = plt.subplots(figsize=(8, 3.6), dpi=100)
        for method, p in lines.items():
            t = np.where(p["ok"], np.maximum(p["t"], 1e-3), np.nan)
            (line,) = ax.plot(p["frame"], t, linewidth=1.0, label=method)
            failed = ~p["ok"]
            if failed.any():
                ax.plot(p["frame"][failed], np.full(int(failed.sum()), 1e-3), "x", color=line.get_color())
        ax.set_yscale("log")
        ax.set_xlabel("frame")
        ax.set_ylabel("translation error (m)")
        ax.set_title(f"{sequence}: error against frame (x = failed)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="best")
        name = f"error_frames_{safe_name(sequence)}"
        written[name] = _save(fig, out / f"{name}.png")
    return written


def pareto_front(points: list[tuple[float, float]]) -> list[int]:
    """Indices of the points (latency, error) no other point beats in both (lower is better),
    sorted by latency."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def plot_pareto(run: RunResults, out_path: str | Path) -> Path | None:
    """Accuracy against latency against storage of every successful method (single-shot and
    sequential alike): x = median latency (ms), y = the run's error statistic (m), marker area
    by storage, the Pareto front joined. None when fewer than one method has all three."""
    plt = _pyplot()
    from locbench.reports.tables import format_bytes

    statistic = run.error_statistic
    rows = []
    for name, m in run.methods.items():
        latency = stat(m.summary, "latency_ms", "p50") if m.ok else None
        error = stat(m.summary, "translation_error_m", statistic) if m.ok else None
        if latency is not None and error is not None:
            rows.append((name, latency, max(error, 1e-3), m.storage_bytes))
    if not rows:
        return None
    storages = [r[3] for r in rows if r[3]]
    largest = max(storages) if storages else 1.0
    fig, ax = plt.subplots(figsize=(6.8, 4.8), dpi=100)
    for name, latency, error, storage in rows:
        size = 40 + 600 * math.sqrt((storage or 0) / largest)
        ax.scatter([latency], [error], s=size, alpha=0.55)
        ax.annotate(f"{name}\n{format_bytes(storage)}", (latency, error), fontsize=8,
                    xytext=(6, 6), textcoords="offset points")
    front = pareto_front([(r[1], r[2]) for r in rows])
    ax.plot([rows[i][1] for i in front], [rows[i][2] for i in front], "k--", linewidth=1, label="Pareto front")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("median latency per scan (ms)")
    ax.set_ylabel(f"{statistic} translation error (m)")
    ax.margins(x=0.35, y=0.35)
    ax.set_title("Accuracy vs latency vs storage (marker area ~ storage)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return _save(fig, out_path)


def _method_errors(run: RunResults, method: str) -> tuple[np.ndarray, np.ndarray, int]:
    """Translation and rotation errors of all query frames of a method (failed = inf), frames."""
    ts, rs = [], []
    for sequence in run.sequence_names:
        frames = _frames_or_none(run, method, sequence)
        if frames is None or "translation_error_m" not in frames:
            continue
        t = frames["translation_error_m"].copy()
        r = frames.get("rotation_error_deg", np.full_like(t, np.nan)).copy()
        if "status" in frames:
            failed = frames["status"] != "ok"
            t[failed] = np.inf
            r[failed] = np.inf
        t[np.isnan(t)] = np.inf
        r[np.isnan(r)] = np.inf
        ts.append(t)
        rs.append(r)
    if not ts:
        return np.zeros(0), np.zeros(0), 0
    t, r = np.concatenate(ts), np.concatenate(rs)
    return t, r, len(t)


def plot_error_cdfs(run: RunResults, out_path: str | Path) -> Path | None:
    """Translation and rotation error CDFs per method in one PNG; None when no frames exist."""
    plt = _pyplot()
    curves = {m: _method_errors(run, m) for m in run.methods if run.methods[m].ok}
    curves = {m: c for m, c in curves.items() if c[2] > 0}
    if not curves:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), dpi=100)
    for method, (t, r, n) in curves.items():
        for ax, errors in ((axes[0], t), (axes[1], r)):
            finite = np.sort(errors[np.isfinite(errors)])
            if not len(finite):
                continue
            fraction = np.arange(1, len(finite) + 1) / n
            style = "--" if run.methods[method].sequential else "-"
            ax.step(np.maximum(finite, 1e-3), fraction, style, where="post", label=method)
    from matplotlib.ticker import NullFormatter

    for ax, label in ((axes[0], "translation error (m)"), (axes[1], "rotation error (°)")):
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(label)
        ax.set_ylabel("fraction of query frames")
        ax.set_ylim(0, 1.02)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower right")
    fig.suptitle("Error CDF (failed frames never reach the curve)")
    return _save(fig, out_path)


def _save(fig, out_path: str | Path, *, tight: bool = True) -> Path:
    """Lay out, write and close a figure; returns the PNG's path."""
    plt = _pyplot()
    if tight:
        fig.tight_layout()
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def plot_scaling(result: dict[str, Any], out_path: str | Path) -> Path:
    """Median query latency and storage against map size (log-log), one line per method, with
    the fitted slope in the legend. `result` is the content of scale.json."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), dpi=100)
    for name, method in result.get("methods", {}).items():
        points = [p for p in method.get("points", []) if p.get("status", "ok") == "ok"]
        if not points:
            continue
        sizes = np.array([p["map_frames"] for p in points], float)
        latency = np.array([p["latency_ms_median"] for p in points], float)
        storage = np.array([max(p["storage_bytes"], 1) for p in points], float)
        for ax, values, fit in ((axes[0], latency, method.get("latency") or {}),
                                (axes[1], storage, method.get("storage") or {})):
            slope = fit.get("slope")
            slope_text = "?" if slope is None else f"{slope:.2f}"
            ax.plot(sizes, values, "o-", label=f"{name} (slope {slope_text}, {fit.get('complexity', '?')})")
    from matplotlib.ticker import NullFormatter

    for ax, label in ((axes[0], "median query latency (ms)"), (axes[1], "storage (bytes)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("map size (frames)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(f"Scaling with map size ({result.get('dataset', '?')})")
    return _save(fig, out_path)
