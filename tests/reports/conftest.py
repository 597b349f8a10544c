"""Run-folder fixtures written in the results.json schema (v1), with per-frame CSVs and poses."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

CSV_COLUMNS = ["frame", "timestamp", "status", "reason", "latency_ms", "translation_error_m",
               "rotation_error_deg", "tx", "ty", "tz", "qw", "qx", "qy", "qz",
               "gt_tx", "gt_ty", "gt_tz", "gt_qw", "gt_qx", "gt_qy", "gt_qz"]

DEFAULT_METHODS = {
    "pointloc": {"error_m": 2.0, "latency_ms": 20.0, "storage_bytes": 13_000_000, "trains": True},
    "vlad": {"error_m": 5.0, "latency_ms": 40.0, "storage_bytes": 280_000_000, "retrieval": True,
             "failed_frames": 3},
    "kiss": {"error_m": 0.5, "latency_ms": 30.0, "storage_bytes": 1_000_000, "sequential": True},
}


def _stats(t: np.ndarray, r: np.ndarray, lat: np.ndarray, ok: np.ndarray, retrieval: bool,
           sequential: bool) -> dict:
    def summary(x: np.ndarray) -> dict:
        if not len(x):
            return {k: None for k in ("mean", "median", "rmse", "p90", "p95", "max")}
        return {"mean": float(x.mean()), "median": float(np.median(x)),
                "rmse": float(np.sqrt((x ** 2).mean())), "p90": float(np.percentile(x, 90)),
                "p95": float(np.percentile(x, 95)), "max": float(x.max())}

    n = len(t)
    recall = {}
    for key, (tm, rd) in {"0.25m_2deg": (0.25, 2), "0.5m_5deg": (0.5, 5), "1m_10deg": (1, 10),
                          "5m_10deg": (5, 10)}.items():
        recall[key] = float(np.sum(ok & (t <= tm) & (r <= rd)) / n) if n else 0.0
    stats = {"frames": int(n), "failed_frames": int((~ok).sum()),
             "failure_reasons": {"no_convergence": int((~ok).sum())} if (~ok).any() else {},
             "translation_error_m": summary(t[ok]), "rotation_error_deg": summary(r[ok]),
             "recall": recall,
             "latency_ms": {"mean": float(lat.mean()), "p50": float(np.median(lat)),
                            "p90": float(np.percentile(lat, 90)), "p95": float(np.percentile(lat, 95)),
                            "p99": float(np.percentile(lat, 99))},
             "hz": float(1000.0 / lat.mean())}
    if retrieval:
        stats["place_recognition"] = {"radius_m": 25, "recall@1": 0.6, "recall@1%": 0.8,
                                      "recall@N": {"1": 0.6, "5": 0.7, "10": 0.75, "25": 0.8}}
    if sequential:
        stats["rpe"] = {"10m": {"translation_pct": 1.0, "rotation_deg_per_m": 0.01}}
    return stats


def write_run(root: Path, methods: dict | None = None, *, sequences=("full6", "town/loop2"),
              frames: int = 40, environment: str = "outdoor", seed: int = 0,
              calibration_seconds: float | None = None, failed_methods=(), name: str = "test-run",
              map_frames: int = 200) -> Path:
    """Write a run folder: results.json, manifest.json, frames/*.csv and poses/*.kitti.txt."""
    methods = DEFAULT_METHODS if methods is None else methods
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    results = {"schema_version": 1, "name": name, "created": "2025-01-01T00:00:00",
               "dataset": "synthetic-town", "environment": environment, "map_frames": map_frames,
               "methods": {}, "some_future_key": {"ignored": True}}
    gt_by_seq = {}
    for s_index, seq in enumerate(sequences):
        angle = np.linspace(0, 2 * np.pi, frames, endpoint=False)
        gt_by_seq[seq] = np.stack([50 * np.cos(angle) + 10 * s_index, 30 * np.sin(angle),
                                   np.zeros(frames)], axis=1)
        poses = np.tile(np.eye(4), (frames, 1, 1))
        poses[:, :3, 3] = gt_by_seq[seq]
        stem = seq.replace("/", "__")
        (root / "poses" / "groundtruth").mkdir(parents=True, exist_ok=True)
        np.savetxt(root / "poses" / "groundtruth" / f"groundtruth.{stem}.kitti.txt", poses[:, :3, :].reshape(-1, 12))
    for m_name, spec in methods.items():
        failed_method = m_name in failed_methods
        entry = {"localizer": spec.get("localizer", m_name), "sequential": spec.get("sequential", False),
                 "trains": spec.get("trains", False), "status": "failed" if failed_method else "ok",
                 "error": "Traceback (most recent call last):\n  ...\nRuntimeError: out of memory"
                 if failed_method else None,
                 "storage_bytes": spec.get("storage_bytes", 1000), "fit_seconds": spec.get("fit_seconds", 3.0),
                 "fit_cached": False, "peak_rss_bytes": spec.get("peak_rss_bytes", 500_000_000),
                 "summary": {}, "sequences": {}, "extra_field": 1}
        if not failed_method:
            all_t, all_r, all_lat, all_ok = [], [], [], []
            for seq in sequences:
                gt = gt_by_seq[seq]
                t = np.abs(rng.normal(spec.get("error_m", 1.0), spec.get("error_m", 1.0) * 0.2, frames))
                r = np.abs(rng.normal(spec.get("error_deg", 1.0), 0.2, frames))
                lat = np.abs(rng.normal(spec.get("latency_ms", 10.0), 0.5, frames))
                ok = np.ones(frames, bool)
                ok[: spec.get("failed_frames", 0)] = False
                direction = rng.normal(size=(frames, 3))
                direction[:, 2] = 0
                direction /= np.linalg.norm(direction, axis=1, keepdims=True)
                est = gt + direction * t[:, None]
                entry["sequences"][seq] = _stats(t, r, lat, ok, spec.get("retrieval", False),
                                                 spec.get("sequential", False))
                m_stem = m_name.replace("/", "__")  # the run folder's file-name form
                folder = root / "frames" / m_stem
                folder.mkdir(parents=True, exist_ok=True)
                stem = seq.replace("/", "__")
                with (folder / f"{stem}.csv").open("w", newline="") as handle:
                    writer = csv.writer(handle)
                    writer.writerow(CSV_COLUMNS + ["icp_fitness"])
                    for i in range(frames):
                        if ok[i]:
                            row = [i, i * 0.1, "ok", "", lat[i], t[i], r[i], *est[i], 1, 0, 0, 0]
                        else:
                            row = [i, i * 0.1, "failed", "no_convergence", lat[i], "", "", "", "", "", "",
                                   "", "", ""]
                        writer.writerow(row + [*gt[i], 1, 0, 0, 0, 0.9])
                poses = np.tile(np.eye(4), (int(ok.sum()), 1, 1))
                poses[:, :3, 3] = est[ok]
                (root / "poses" / m_stem).mkdir(parents=True, exist_ok=True)
                np.savetxt(root / "poses" / m_stem / f"{m_stem}.{stem}.kitti.txt", poses[:, :3, :].reshape(-1, 12))
                all_t.append(t), all_r.append(r), all_lat.append(lat), all_ok.append(ok)
            entry["summary"] = _stats(np.concatenate(all_t), np.concatenate(all_r), np.concatenate(all_lat),
                                      np.concatenate(all_ok), spec.get("retrieval", False),
                                      spec.get("sequential", False))
        results["methods"][m_name] = entry
    (root / "results.json").write_text(json.dumps(results, indent=1))
    manifest = {"locbench_version": "0.1.0", "git_sha": "0123456789abcdef", "threads": 2}
    if calibration_seconds is not None:
        manifest["calibration"] = {"workload": "numpy-mix-v3", "seconds": calibration_seconds}
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    return write_run(tmp_path / "run", failed_methods=())
