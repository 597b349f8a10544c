"""Accuracy, recall and latency metrics (pure numpy).

Poses are T_world_sensor 4x4 arrays, stacked as (K, 4, 4). Translation error is the 3-D Euclidean
distance in metres; rotation error is 2 * arccos(min(1, |<q_est, q_gt>|)) in degrees. No trajectory
alignment by default: global localization answers in the map frame.
"""

from __future__ import annotations

import math
from typing import Iterable, Sequence as Seq

import numpy as np

from locbench.geometry import rotation_angle, rotation_to_quaternion

DEFAULT_RECALL_THRESHOLDS: tuple[tuple[float, float], ...] = ((0.25, 2.0), (0.5, 5.0), (1.0, 10.0), (5.0, 10.0))
PLACE_RECOGNITION_NS: tuple[int, ...] = (1, 5, 10, 25)


def _stack(poses: np.ndarray) -> np.ndarray:
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim == 2:
        p = p[None]
    if p.shape[1:] != (4, 4):
        raise ValueError(f"poses must have shape (K, 4, 4), got {p.shape}")
    return p


def quaternions(poses: np.ndarray) -> np.ndarray:
    """(K, 4) w-first unit quaternions (w >= 0) of (K, 4, 4) poses."""
    return np.array([rotation_to_quaternion(m[:3, :3]) for m in _stack(poses)]).reshape(-1, 4)


def translation_errors(estimated: np.ndarray, ground_truth: np.ndarray) -> np.ndarray:
    """(K,) metres between estimated and true positions."""
    e, g = _stack(estimated), _stack(ground_truth)
    return np.linalg.norm(e[:, :3, 3] - g[:, :3, 3], axis=1)


def rotation_errors_deg(estimated: np.ndarray, ground_truth: np.ndarray) -> np.ndarray:
    """(K,) degrees: 2 * arccos(min(1, |<q_est, q_gt>|))."""
    qe, qg = quaternions(estimated), quaternions(ground_truth)
    dots = np.minimum(1.0, np.abs(np.sum(qe * qg, axis=1)))
    return np.degrees(2.0 * np.arccos(dots))


def _clean(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def error_stats(values: np.ndarray) -> dict[str, float | None]:
    """mean, median, rmse, p90, p95, max of the values (None for each when there are none)."""
    v = np.asarray(values, dtype=np.float64)
    keys = ("mean", "median", "rmse", "p90", "p95", "max")
    if v.size == 0:
        return dict.fromkeys(keys)
    return {
        "mean": _clean(v.mean()),
        "median": _clean(np.median(v)),
        "rmse": _clean(np.sqrt(np.mean(v ** 2))),
        "p90": _clean(np.percentile(v, 90)),
        "p95": _clean(np.percentile(v, 95)),
        "max": _clean(v.max()),
    }


def threshold_key(metres: float, degrees: float) -> str:
    return f"{metres:g}m_{degrees:g}deg"


def recall_at_thresholds(translation_m: np.ndarray, rotation_deg: np.ndarray, succeeded: np.ndarray,
                         thresholds: Iterable[tuple[float, float]] = DEFAULT_RECALL_THRESHOLDS) -> dict[str, float | None]:
    """Share of all frames within (metres, degrees); failed frames count as misses."""
    ok = np.asarray(succeeded, dtype=bool)
    t = np.where(ok, np.asarray(translation_m, dtype=np.float64), np.inf)
    r = np.where(ok, np.asarray(rotation_deg, dtype=np.float64), np.inf)
    out = {}
    for metres, degrees in thresholds:
        out[threshold_key(metres, degrees)] = float(np.mean((t <= metres) & (r <= degrees))) if ok.size else None
    return out


def latency_stats(latencies_ms: np.ndarray) -> tuple[dict[str, float | None], float | None]:
    """Latency percentiles (ms) and the rate in Hz (1000 / mean latency)."""
    v = np.asarray(latencies_ms, dtype=np.float64)
    v = v[np.isfinite(v)]
    keys = ("mean", "p50", "p90", "p95", "p99")
    if v.size == 0:
        return dict.fromkeys(keys), None
    stats = {"mean": float(v.mean()), "p50": float(np.percentile(v, 50)), "p90": float(np.percentile(v, 90)),
             "p95": float(np.percentile(v, 95)), "p99": float(np.percentile(v, 99))}
    return stats, (1000.0 / stats["mean"] if stats["mean"] > 0 else None)


def place_recognition_recall(candidate_positions: Seq[np.ndarray | None], query_positions: np.ndarray,
                             map_positions: np.ndarray, radius_m: float,
                             ns: Iterable[int] = PLACE_RECOGNITION_NS) -> dict:
    """PointNetVLAD-protocol recall: a query is a hit at N when one of its top-N retrieved map
    positions lies within radius_m of its true position. Queries with no map frame within
    radius_m cannot be answered and are left out (as in the protocol); a query whose localization
    failed (None) counts as a miss. recall@1% uses N = max(1, round(1 % of the map size))."""
    q = np.asarray(query_positions, dtype=np.float64).reshape(-1, 3)
    m = np.asarray(map_positions, dtype=np.float64).reshape(-1, 3)
    n_one_percent = max(1, int(round(0.01 * len(m))))
    ns = sorted(set(int(n) for n in ns))
    eligible = []
    for i in range(len(q)):
        d = np.linalg.norm(m - q[i], axis=1)
        eligible.append(bool(np.any(d <= radius_m)))
    hits: dict[int, list[bool]] = {n: [] for n in (*ns, n_one_percent)}
    for i, cands in enumerate(candidate_positions):
        if not eligible[i]:
            continue
        if cands is None or len(cands) == 0:
            dist = np.array([np.inf])
        else:
            dist = np.linalg.norm(np.asarray(cands, dtype=np.float64).reshape(-1, 3) - q[i], axis=1)
        for n in hits:
            hits[n].append(bool(np.any(dist[:n] <= radius_m)))
    def share(n: int) -> float | None:
        return float(np.mean(hits[n])) if hits[n] else None
    return {
        "radius_m": float(radius_m),
        "queries": int(sum(eligible)),
        "recall@1": share(1) if 1 in hits else None,
        "recall@1%": share(n_one_percent),
        "one_percent_n": n_one_percent,
        "recall@N": {str(n): share(n) for n in ns},
    }


def relative_pose_error(estimated: np.ndarray, ground_truth: np.ndarray,
                        distances_m: Iterable[float]) -> dict[str, dict[str, float | None]]:
    """KITTI-style RPE: for every start frame, the first frame at least d metres further along the
    true path; error of the relative motion, as translation % of d and rotation degrees per metre."""
    e, g = _stack(estimated), _stack(ground_truth)
    steps = np.linalg.norm(np.diff(g[:, :3, 3], axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(steps)])
    out: dict[str, dict[str, float | None]] = {}
    for d in distances_m:
        t_pct, r_per_m = [], []
        for i in range(len(g)):
            j = int(np.searchsorted(along, along[i] + d))
            if j >= len(g):
                break
            rel_gt = np.linalg.inv(g[i]) @ g[j]
            rel_est = np.linalg.inv(e[i]) @ e[j]
            err = np.linalg.inv(rel_gt) @ rel_est
            length = along[j] - along[i]
            t_pct.append(100.0 * np.linalg.norm(err[:3, 3]) / length)
            r_per_m.append(np.degrees(rotation_angle(err[:3, :3])) / length)
        out[f"{d:g}m"] = {
            "pairs": len(t_pct),
            "translation_pct": float(np.mean(t_pct)) if t_pct else None,
            "rotation_deg_per_m": float(np.mean(r_per_m)) if r_per_m else None,
        }
    return out


def umeyama_alignment(source: np.ndarray, target: np.ndarray, with_scale: bool = False) -> tuple[np.ndarray, float]:
    """Least-squares similarity (Umeyama 1991) mapping source (K,3) onto target (K,3).

    Returns (T 4x4 rigid part, scale). Used only for odometry-only comparisons, and recorded."""
    x = np.asarray(source, dtype=np.float64)
    y = np.asarray(target, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 2 or x.shape[1] != 3 or len(x) < 3:
        raise ValueError("umeyama_alignment needs two (K, 3) arrays with K >= 3")
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    cov = yc.T @ xc / len(x)
    u, s, vt = np.linalg.svd(cov)
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1
    r = u @ sign @ vt
    scale = float(np.trace(np.diag(s) @ sign) / np.mean(np.sum(xc ** 2, axis=1))) if with_scale else 1.0
    t = my - scale * r @ mx
    out = np.eye(4)
    out[:3, :3] = r
    out[:3, 3] = t
    return out, scale


def sequence_stats(*, estimated: np.ndarray, ground_truth: np.ndarray, succeeded: np.ndarray,
                   latencies_ms: np.ndarray, reasons: Seq[str] = (),
                   thresholds: Iterable[tuple[float, float]] = DEFAULT_RECALL_THRESHOLDS,
                   rpe_distances_m: Iterable[float] | None = None) -> dict:
    """All per-sequence numbers of results.json for one method.

    estimated/ground_truth (K, 4, 4) (rows of failed frames are ignored); succeeded (K,) bool.
    Error statistics are over frames that succeeded; failures count as misses in recall and are
    reported with their reasons."""
    ok = np.asarray(succeeded, dtype=bool)
    k = int(ok.size)
    t_err = np.full(k, np.nan)
    r_err = np.full(k, np.nan)
    if ok.any():
        e, g = _stack(estimated)[ok], _stack(ground_truth)[ok]
        t_err[ok] = translation_errors(e, g)
        r_err[ok] = rotation_errors_deg(e, g)
    failure_reasons: dict[str, int] = {}
    for reason, good in zip(reasons, ok):
        if not good:
            failure_reasons[reason or "unknown"] = failure_reasons.get(reason or "unknown", 0) + 1
    latency, hz = latency_stats(latencies_ms)
    stats = {
        "frames": k,
        "failed_frames": int(k - ok.sum()),
        "failure_reasons": failure_reasons,
        "translation_error_m": error_stats(t_err[ok]),
        "rotation_error_deg": error_stats(r_err[ok]),
        "recall": recall_at_thresholds(t_err, r_err, ok, thresholds),
        "latency_ms": latency,
        "hz": hz,
    }
    if rpe_distances_m is not None and ok.all() and k >= 2:
        stats["rpe"] = relative_pose_error(estimated, ground_truth, rpe_distances_m)
    return stats


def ceil_percent(n: int, percent: float) -> int:
    return max(1, math.ceil(n * percent / 100.0))
