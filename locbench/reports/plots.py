"""Plots of a run and of a scaling study (matplotlib, Agg backend; imported only inside functions).

- `plot_trajectories`: top view (x-y) of ground truth and each method's estimates per query
  sequence, as in the paper's figures; failed frames are left out of a method's line.
- `plot_error_cdfs`: cumulative distribution of translation and rotation error per method over
  all query frames; failed frames count as infinite error, so a curve tops out below 1.
- `plot_scaling`: query latency and storage against map size (log-log) from a scale.json result.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from locbench.reports.runfolder import RunResults, file_stem, read_frames, read_kitti_poses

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
        written[f"trajectory_{file_stem(sequence)}"] = _save(fig, out / f"trajectory_{file_stem(sequence)}.png")
    return written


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


def _save(fig, out_path: str | Path) -> Path:
    """Lay out, write and close a figure; returns the PNG's path."""
    plt = _pyplot()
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
