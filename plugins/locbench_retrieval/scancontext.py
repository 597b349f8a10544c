"""Scan Context (Kim & Kim, IROS 2018): a training-free place descriptor whose column shift is the yaw.

Descriptor of one scan (sensor frame, z up, metres):
- polar grid in the xy plane: ring r covers [r, r+1) * max_range / num_rings (m), sector s covers
  azimuth [s, s+1) * 2 pi / num_sectors (rad, atan2(y, x) wrapped to [0, 2 pi));
- cell value: the highest point's z + sensor_height_m (m), clipped at 0; empty cells are 0;
- matrix (num_rings, num_sectors) float32; ring key: per-ring mean over sectors (num_rings,).

Matching a query Q against a map entry C: for every column shift n, the mean cosine distance
between Q[:, j] and C[:, (j + n) mod S] over columns non-empty in both; the distance is the minimum
over n. If column j of the query matches column j + n of the map scan, the query sensor is turned
by +n sectors relative to the map sensor about z, so T_world_query = T_world_map @ Rz(n * 2 pi / S).
Candidates come from the ring-key KD-tree (rotation invariant) and are re-ranked by that distance.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from locbench.environments import fit_environment
from locbench.errors import LocalizerError
from locbench.protocols import Candidate, FitContext
from locbench.types import PointCloud, Pose, Sequence, validate_points
from locbench.results import write_json
from locbench_retrieval.common import (RetrievalLocalizer, estimate_max_range,
                                       required_candidate_count)
from locbench_retrieval.config import ScanContextConfig
from locbench_retrieval.database import DescriptorDatabase

STATE_VERSION = 1


def scan_context(points: np.ndarray, num_rings: int, num_sectors: int, max_range_m: float,
                 sensor_height_m: float) -> tuple[np.ndarray, int]:
    """Scan Context matrix (num_rings, num_sectors) float32 of points (N, 3|4) in the sensor frame,
    and the number of points that fell inside the grid."""
    xyz = np.asarray(points)[:, :3]
    x, y = xyz[:, 0].astype(np.float64), xyz[:, 1].astype(np.float64)
    radius = np.hypot(x, y)
    inside = (radius < max_range_m) & (radius > 1e-6)
    radius, x, y = radius[inside], x[inside], y[inside]
    height = np.maximum(xyz[inside, 2].astype(np.float64) + sensor_height_m, 0.0)
    ring = np.minimum((radius * (num_rings / max_range_m)).astype(np.int64), num_rings - 1)
    azimuth = np.mod(np.arctan2(y, x), 2 * np.pi)
    sector = np.minimum((azimuth * (num_sectors / (2 * np.pi))).astype(np.int64), num_sectors - 1)
    flat = np.zeros(num_rings * num_sectors, dtype=np.float64)
    np.maximum.at(flat, ring * num_sectors + sector, height)
    return flat.reshape(num_rings, num_sectors).astype(np.float32), int(inside.sum())


def ring_key(descriptor: np.ndarray) -> np.ndarray:
    """Rotation-invariant key (..., num_rings): mean of each ring over its sectors."""
    return descriptor.mean(axis=-1).astype(np.float32)


def _unit_columns(descriptors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Columns scaled to unit norm (empty columns stay 0) and the non-empty mask (..., S)."""
    norms = np.sqrt(np.einsum("...rs,...rs->...s", descriptors, descriptors))[..., None, :]
    nonempty = norms > 0
    unit = np.divide(descriptors, norms, out=np.zeros_like(descriptors), where=nonempty)
    return unit, nonempty[..., 0, :]


def shift_distances(query: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """Scan Context distance of query (R, S) to candidates (K, R, S) at every column shift.

    Returns (K, S) float: entry [k, n] = 1 - mean over columns j non-empty in both of
    cos(query[:, j], candidates[k][:, (j + n) mod S]); 1.0 when no column pair is non-empty."""
    num_sectors = query.shape[-1]
    q_unit, q_nonempty = _unit_columns(np.asarray(query, dtype=np.float32))
    c_unit, c_nonempty = _unit_columns(np.asarray(candidates, dtype=np.float32))
    # Circular cross-correlation along the sectors by FFT in float32 (agrees with a direct sum
    # to ~1e-6; O(K R S log S)):
    # summed[k, n] = sum_j q_unit[:, j] . c_unit[k][:, (j + n) mod S]
    spectrum = np.einsum("rf,krf->kf", np.conj(np.fft.rfft(q_unit, axis=-1)), np.fft.rfft(c_unit, axis=-1))
    summed = np.fft.irfft(spectrum, n=num_sectors, axis=-1)
    # counts[k, n] = number of columns j non-empty in the query and in candidate column j + n
    counts = np.rint(np.fft.irfft(np.conj(np.fft.rfft(q_nonempty.astype(np.float32)))[None]
                                  * np.fft.rfft(c_nonempty.astype(np.float32), axis=-1),
                                  n=num_sectors, axis=-1))
    return np.where(counts > 0, 1.0 - summed / np.maximum(counts, 1.0), 1.0)


def best_shift(distances: np.ndarray, refine: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per candidate (K, S) distances: the minimum distance (K,) and the shift in sectors (K,)
    (float; sub-sector by a parabola through the minimum and its two circular neighbours)."""
    k_idx = np.arange(len(distances))
    n = np.argmin(distances, axis=1)
    minimum = distances[k_idx, n]
    shift = n.astype(np.float64)
    if refine:
        num_sectors = distances.shape[1]
        left = distances[k_idx, (n - 1) % num_sectors]
        right = distances[k_idx, (n + 1) % num_sectors]
        curvature = left - 2 * minimum + right
        offset = np.where(curvature > 1e-12, 0.5 * (left - right) / np.maximum(curvature, 1e-12), 0.0)
        shift += np.clip(offset, -0.5, 0.5)
    return minimum, shift


class ScanContextLocalizer(RetrievalLocalizer):
    """Single-shot Scan Context localizer: the answer is the best map frame's pose turned by the
    estimated yaw offset. `candidates(cloud, k)` gives ranked pose hypotheses (e.g. for ICP)."""

    sequential = False
    trains = False

    def __init__(self, config: ScanContextConfig):
        super().__init__(config)
        self.database: DescriptorDatabase | None = None
        self.max_range_m: float | None = None

    # -- fitting -------------------------------------------------------------------------------
    def fit(self, map_sequences: list[Sequence], context: FitContext) -> None:
        cfg = self.config
        environment = fit_environment(map_sequences, context)
        self.max_range_m = float(cfg.max_range_m or estimate_max_range(map_sequences, environment))
        descriptors, poses = [], []
        for seq in map_sequences:
            seq_poses = seq.frame_poses
            for i in range(len(seq)):
                descriptor, _ = self.describe(seq[i].points)
                descriptors.append(descriptor)
                poses.append(seq_poses[i])
        if not descriptors:
            raise LocalizerError("scancontext: the map sequences hold no frames")
        matrices = np.stack(descriptors)
        self.database = DescriptorDatabase(ring_key(matrices), np.stack(poses),
                                           extras={"scan_context": matrices},
                                           backend=cfg.search_backend)
        context.logger.info("scancontext: %d map frames, range %.1f m, backend %s",
                            len(self.database), self.max_range_m, self.database.backend)

    def describe(self, points: np.ndarray) -> tuple[np.ndarray, int]:
        """Scan Context matrix (R, S) of a scan and the count of points inside the grid."""
        if self.max_range_m is None:
            raise LocalizerError("scancontext: not fitted (call fit() or load() first)")
        cfg = self.config
        return scan_context(points, cfg.num_rings, cfg.num_sectors, self.max_range_m, cfg.sensor_height_m)

    # -- querying ------------------------------------------------------------------------------
    def _require_database(self) -> DescriptorDatabase:
        if self.database is None:
            raise LocalizerError("scancontext: not fitted (call fit() or load() first)")
        return self.database

    def candidates(self, cloud: PointCloud | np.ndarray, k: int | None = None) -> list[Candidate]:
        """Ranked pose hypotheses, best first. k=None: what recall needs (required_candidate_count).

        The max(k, ring_key_candidates) nearest ring keys are re-ranked by Scan Context distance
        and the best k returned, sorted by that distance. (The published method re-ranks 10; the
        pool grows to the k that recall@1% needs, so the top-1 is chosen among at least as many.)
        Each candidate's pose is T_world_map @ Rz(yaw offset)."""
        database = self._require_database()
        cfg = self.config
        points = cloud.points if isinstance(cloud, PointCloud) else cloud
        points = validate_points(points, source="scancontext query")
        t0 = time.perf_counter()
        descriptor, inside = self.describe(points)
        if inside < cfg.min_points_in_range:
            raise LocalizerError(f"scancontext: only {inside} points within {self.max_range_m:.1f} m "
                                 f"(need {cfg.min_points_in_range})")
        key = ring_key(descriptor)
        t1 = time.perf_counter()
        want = required_candidate_count(len(database)) if k is None else max(1, int(k))
        pool = min(len(database), max(want, cfg.ring_key_candidates))
        _, indices = database.search(key, pool)
        indices = indices[0]
        t_key = time.perf_counter()
        distances = shift_distances(descriptor, database.extras["scan_context"][indices])
        minimum, shift = best_shift(distances, cfg.yaw_refinement)
        order = np.argsort(minimum, kind="stable")[:want]
        yaw = shift[order] * (2 * math.pi / cfg.num_sectors)
        turn = np.zeros((len(order), 4, 4))
        turn[:, 0, 0], turn[:, 0, 1] = np.cos(yaw), -np.sin(yaw)
        turn[:, 1, 0], turn[:, 1, 1] = np.sin(yaw), np.cos(yaw)
        turn[:, 2, 2] = turn[:, 3, 3] = 1.0
        map_indices = indices[order]
        poses = database.poses[map_indices] @ turn  # T_world_map @ Rz(yaw)
        result = [Candidate(Pose(pose), float(score), int(map_index))
                  for pose, score, map_index in zip(poses, minimum[order], map_indices)]
        t2 = time.perf_counter()
        self._last_diagnostics = {"descriptor_ms": 1e3 * (t1 - t0), "search_ms": 1e3 * (t2 - t1),
                                  "index_search_ms": 1e3 * (t_key - t1), "candidates": len(result),
                                  "best_distance": float(result[0].score),
                                  "points_in_range": inside}
        return result

    # -- state ---------------------------------------------------------------------------------
    def storage_bytes(self) -> int:
        """The database: ring keys (M, R) float32, Scan Contexts (M, R, S) float32, poses."""
        return self._require_database().storage_bytes()

    def save(self, directory: Path) -> None:
        database = self._require_database()
        directory = Path(directory)
        database.save(directory / "database.npz")
        state = {"version": STATE_VERSION, "max_range_m": self.max_range_m,
                 "config": self.config.model_dump()}
        write_json(directory / "state.json", state)

    def load(self, directory: Path) -> None:
        directory = Path(directory)
        state = _read_json(directory / "state.json")
        if state.get("version") != STATE_VERSION:
            raise LocalizerError(f"{directory}: scancontext state version {state.get('version')!r}, "
                                 f"expected {STATE_VERSION}")
        saved = state.get("config", {})
        for field in ("num_rings", "num_sectors", "sensor_height_m"):
            if saved.get(field) != getattr(self.config, field):
                raise LocalizerError(f"{directory}: saved with {field}={saved.get(field)!r}, "
                                     f"config has {getattr(self.config, field)!r}")
        self.max_range_m = float(state["max_range_m"])
        self.database = DescriptorDatabase.load(directory / "database.npz",
                                                backend=self.config.search_backend)


def _read_json(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise LocalizerError(f"{path}: cannot read localizer state ({exc})") from exc
