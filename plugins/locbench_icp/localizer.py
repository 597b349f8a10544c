"""ICP localizers against a voxelised point map: `icp` (single-shot) and `icp-tracking` (sequential).

Poses are T_world_sensor (4x4 float64) in the map's world frame; points are in the sensor frame,
metres. ICP needs an initial guess: single-shot takes candidate poses from a retrieval localizer
(Scan Context by default, built by the registry as a declared dependency and fitted on the same
map sequences), refines
each and keeps the best by fitness (inlier ratio); tracking starts from the previous estimate moved
by the last inter-frame motion and falls back to the single-shot path when its fitness drops.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from locbench.errors import LocalizerError
from locbench.geometry import orthonormalize_pose
from locbench.protocols import Candidate, FitContext, Localizer
from locbench.types import PointCloud, Pose, Sequence, validate_points
from locbench_icp.config import IcpConfig, IcpTrackingConfig, StageConfig
from locbench_icp.map import build_point_map, crop_range
from locbench_icp.registration import Alignment, MapRegistrar, Stage, voxel_downsample

STATE_VERSION = 1
MAP_FILE = "map_points.npy"
STATE_FILE = "icp_state.json"
RETRIEVAL_DIR = "retrieval"


@runtime_checkable
class GuessProvider(Protocol):
    """Anything that proposes T_world_sensor hypotheses for a scan, best first."""

    def candidates(self, cloud: PointCloud, k: int) -> list[Candidate]: ...


def _candidates_of(provider: Any, cloud: PointCloud, k: int) -> list[Candidate]:
    if hasattr(provider, "candidates"):
        return list(provider.candidates(cloud, k))[:k]
    # A plain localizer: its own answer, then whatever it ranked behind it.
    pose = provider.localize(cloud)
    ranked = list(provider.last_candidates())[:k] if hasattr(provider, "last_candidates") else []
    return ranked or [Candidate(pose, 0.0, -1)]


class IcpLocalizer(Localizer):
    """Single-shot scan-to-map ICP (small_gicp VGICP/GICP) seeded by retrieval candidates."""

    sequential = False
    trains = False

    def __init__(self, config: IcpConfig, guess_provider: Any):
        """guess_provider: a retrieval Localizer (fitted, saved and loaded with this one) or any
        object with `candidates(cloud, k)` (used as is)."""
        super().__init__(config)
        if guess_provider is None:
            raise LocalizerError("icp needs a guess provider: create it with Registry.create('icp'), "
                                 "which builds its retrieval method, or pass one")
        self._provider = guess_provider
        self._map_points: np.ndarray | None = None
        self._params: dict[str, float] = {}
        self._registrar: MapRegistrar | None = None
        self._diagnostics: dict[str, float | int | str | bool] = {}

    # -- fitting ------------------------------------------------------------------------------
    def fit(self, map_sequences: list[Sequence], context: FitContext) -> None:
        cfg = self.config
        self._params = cfg.resolved(context.environment_for(map_sequences))
        self._map_points = build_point_map(
            map_sequences, voxel_m=self._params["map_voxel_m"], max_range_m=self._params["max_range_m"],
            frame_stride=cfg.map_frame_stride, downsample=voxel_downsample)
        context.logger.info("icp: map of %d points (%.1f MB) at %.2f m voxels",
                            len(self._map_points), self._map_points.nbytes / 1e6, self._params["map_voxel_m"])
        self._build_registrar()
        if isinstance(self._provider, Localizer):
            sub_dir = Path(context.work_dir) / RETRIEVAL_DIR
            sub_dir.mkdir(parents=True, exist_ok=True)
            self._provider.fit(map_sequences, dataclasses.replace(context, work_dir=sub_dir))

    def _stages(self, stage_configs: list[StageConfig]) -> list[Stage]:
        voxel = self._params["scan_voxel_m"]
        return [Stage(s.voxel_scale * voxel, s.max_correspondence_scale * voxel, s.max_iterations)
                for s in stage_configs]

    def _all_stage_configs(self) -> list[StageConfig]:
        return list(self.config.stages)

    def _build_registrar(self) -> None:
        assert self._map_points is not None
        self._registrar = MapRegistrar(
            self._map_points, registration_type=self.config.registration,
            stages=self._stages(self._all_stage_configs()),
            covariance_neighbors=self.config.covariance_neighbors, num_threads=self.config.num_threads,
            score_points=self.config.score_points)

    # -- state --------------------------------------------------------------------------------
    def storage_bytes(self) -> int:
        """Map points (float32 xyz) plus the retrieval state used for initial guesses."""
        total = 0 if self._map_points is None else int(self._map_points.nbytes)
        if self._provider is not None and hasattr(self._provider, "storage_bytes"):
            total += int(self._provider.storage_bytes())
        return total

    def save(self, directory: Path) -> None:
        self._require_fitted()
        directory = Path(directory)
        np.save(directory / MAP_FILE, self._map_points)
        state = {"version": STATE_VERSION, "params": self._params,
                 "retrieval_method": self.config.retrieval_method,
                 "retrieval_config": self.config.retrieval_config,
                 "retrieval_saved": isinstance(self._provider, Localizer)}
        (directory / STATE_FILE).write_text(json.dumps(state, indent=2))
        if isinstance(self._provider, Localizer):
            (directory / RETRIEVAL_DIR).mkdir()
            self._provider.save(directory / RETRIEVAL_DIR)

    def load(self, directory: Path) -> None:
        directory = Path(directory)
        try:
            state = json.loads((directory / STATE_FILE).read_text())
            self._map_points = np.load(directory / MAP_FILE)
        except (OSError, ValueError) as exc:
            raise LocalizerError(f"{directory}: cannot read the icp state ({exc})") from exc
        if state.get("version") != STATE_VERSION:
            raise LocalizerError(f"{directory}: icp state version {state.get('version')} != {STATE_VERSION}")
        self._params = {k: float(v) for k, v in state["params"].items()}
        self._build_registrar()
        if state.get("retrieval_saved") and isinstance(self._provider, Localizer):
            self._provider.load(directory / RETRIEVAL_DIR)

    def _require_fitted(self) -> None:
        if self._registrar is None or self._map_points is None:
            raise LocalizerError("icp: not fitted (call fit() or load() first)")

    # -- localisation -------------------------------------------------------------------------
    def frame_diagnostics(self) -> dict[str, float | int | str | bool]:
        return dict(self._diagnostics)

    def _prepare(self, cloud: PointCloud):
        self._require_fitted()
        points = crop_range(validate_points(cloud.points, source="icp input scan"), self._params["max_range_m"])
        source = self._registrar.prepare_scan(points, self._params["scan_voxel_m"])
        if source.size() < self.config.min_scan_points:
            raise LocalizerError(f"icp: only {source.size()} points left after cropping to "
                                 f"{self._params['max_range_m']} m and voxelising "
                                 f"(need {self.config.min_scan_points})")
        return source

    def _inlier_distance(self) -> float:
        return self.config.inlier_scale * self._params["scan_voxel_m"]

    def _global(self, cloud: PointCloud, source) -> Alignment:
        """Refine each retrieval candidate; keep the highest inlier ratio (then lowest RMSE)."""
        cfg = self.config
        candidates = _candidates_of(self._provider, cloud, cfg.num_candidates)
        if not candidates:
            raise LocalizerError("icp: the retrieval localizer proposed no candidate pose")
        stages = self._stages(cfg.stages)
        best: Alignment | None = None
        best_rank = -1
        tried = 0
        for rank, cand in enumerate(candidates):
            result = self._registrar.align(source, cand.pose.matrix, stages=stages,
                                           inlier_distance_m=self._inlier_distance())
            tried += 1
            if not np.all(np.isfinite(result.T_world_sensor)):
                continue
            if best is None or (result.inlier_ratio, -result.inlier_rmse_m) > (best.inlier_ratio, -best.inlier_rmse_m):
                best, best_rank = result, rank
            if cfg.accept_fitness is not None and best.inlier_ratio >= cfg.accept_fitness:
                break
        if best is None:
            raise LocalizerError("icp: registration diverged from every candidate pose")
        self._diagnostics = {"candidates_tried": tried, "candidate_rank": best_rank}
        return best

    def _finish(self, result: Alignment, mode: str) -> Pose:
        cfg = self.config
        converged = bool(result.converged and result.inlier_ratio >= cfg.min_fitness)
        self._diagnostics.update({
            "fitness": round(result.inlier_ratio, 6), "inlier_rmse_m": round(result.inlier_rmse_m, 6),
            "converged": converged, "icp_iterations": result.iterations,
            "scan_points": result.num_source_points, "mode": mode})
        if cfg.reject_below_fitness is not None and result.inlier_ratio < cfg.reject_below_fitness:
            raise LocalizerError(f"icp: best fitness {result.inlier_ratio:.3f} is below "
                                 f"reject_below_fitness={cfg.reject_below_fitness}")
        # Re-orthonormalise the rotation so accumulated float error never fails validation.
        return Pose(orthonormalize_pose(result.T_world_sensor))

    def localize(self, cloud: PointCloud) -> Pose:
        self._diagnostics = {}
        source = self._prepare(cloud)
        return self._finish(self._global(cloud, source), "global")


class IcpTrackingLocalizer(IcpLocalizer):
    """Sequential ICP: previous estimate + constant-velocity prediction, re-initialised globally
    (retrieval candidates) on the first frame and whenever tracking fitness < reinit_fitness."""

    sequential = True

    def __init__(self, config: IcpTrackingConfig, guess_provider: Any):
        super().__init__(config, guess_provider)
        self._previous: np.ndarray | None = None
        self._velocity = np.eye(4)  # T_prev^-1 @ T_current of the last frame pair
        self._track: list[tuple[float, np.ndarray]] = []  # (stamp, estimate) of the frames since a jump

    def _all_stage_configs(self) -> list[StageConfig]:
        return list(self.config.stages) + list(self.config.tracking_stages)

    def reset(self, sequence: Sequence) -> None:
        self._previous = None
        self._velocity = np.eye(4)
        self._track = []

    def _deskew_motion(self) -> tuple[np.ndarray, float]:
        """(motion, interval s) of the constant velocity used for deskewing: from the estimate
        deskew_baseline_frames back (or the oldest since the last jump) to the previous one."""
        if len(self._track) < 2:
            return np.eye(4), 0.0
        oldest = max(0, len(self._track) - 1 - self.config.deskew_baseline_frames)
        (t0, p0), (t1, p1) = self._track[oldest], self._track[-1]
        return np.linalg.inv(p0) @ p1, t1 - t0

    def localize(self, cloud: PointCloud) -> Pose:
        cfg = self.config
        self._diagnostics = {}
        if cfg.deskew and cloud.point_times is not None:
            motion, interval_s = self._deskew_motion()
            if interval_s > 0:
                from locbench.deskew import deskew_cloud

                cloud = deskew_cloud(cloud, motion, interval_s)
                self._diagnostics["deskewed"] = True
        source = self._prepare(cloud)
        mode = "global"
        result: Alignment | None = None
        if self._previous is not None:
            # Constant velocity first; then standing still (a stop or a reversal breaks the former).
            predictions = [self._previous @ self._velocity] if cfg.constant_velocity else []
            if not predictions or not np.array_equal(self._velocity, np.eye(4)):
                predictions.append(self._previous)
            for attempt, predicted in enumerate(predictions):
                tracked = self._registrar.align(source, predicted, stages=self._stages(cfg.tracking_stages),
                                                inlier_distance_m=self._inlier_distance())
                if (tracked.converged and tracked.inlier_ratio >= cfg.reinit_fitness
                        and np.all(np.isfinite(tracked.T_world_sensor))):
                    result, mode = tracked, "tracking"
                    self._diagnostics["tracking_attempts"] = attempt + 1
                    break
        if result is None:
            result = self._global(cloud, source)
            mode = "global" if self._previous is None else "reinitialised"
        pose = self._finish(result, mode)
        # The last inter-frame motion predicts the next one, unless it is a jump (a kidnapping, or
        # a re-initialisation far from the previous estimate): then predict from rest.
        self._velocity = np.eye(4)
        if self._previous is not None:
            motion = np.linalg.inv(self._previous) @ pose.matrix
            if np.linalg.norm(motion[:3, 3]) <= cfg.max_frame_motion_scale * self._params["scan_voxel_m"]:
                self._velocity = motion
            else:
                self._track = []
        self._previous = pose.matrix.copy()
        self._track = self._track[-cfg.deskew_baseline_frames:] + [(float(cloud.timestamp), pose.matrix.copy())]
        return pose
