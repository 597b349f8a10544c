"""`kiss` / `kiss-odometry`: KISS-ICP odometry in an iSAM2 pose graph anchored by absolute fixes.

Frames: KISS-ICP gives T_odom_sensor (odometry frame = first scan's sensor frame); the graph holds
T_world_sensor of every frame of the current sequence, keyed by frame number. Per frame:
1. odometry -> BetweenFactorPose3(k-1, k, T_odom_{k-1}^-1 T_odom_k), iSAM2 update (scans with
   per-point times are deskewed by KISS-ICP, and the global localizer is handed the scan deskewed
   with that odometry motion);
2. if a fix is due (no anchor yet; or, with `fixes`, k - last fix >= fix_every_frames or the
   marginal position std of frame k > fix_when_position_std_m) the global localizer (`icp`
   single-shot by default) localizes the scan and, when it reports convergence, a Huber-robust
   PriorFactorPose3 is added;
3. localize() returns the online estimate of frame k. The smoothed trajectory (the final iSAM2
   estimate of every frame) is in sequence_outputs().
Until the first accepted fix there is no world frame: those frames raise LocalizerError, but their
odometry is kept and they appear in the smoothed trajectory once the anchor arrives.

Odometry can break (KISS-ICP loses track on long steps or sparse scans); a Huber prior would then
reject the *correct* fixes as outliers. So a fix farther than the gate (fix_gate_m / fix_gate_deg)
from the current estimate is held as *suspect* and another fix is asked for at the next frame; when
two suspects agree with each other through the odometry between them, the graph is re-anchored: a
new segment starts at the first suspect (the old segment keeps the frames before it). When instead
the fixes of three consecutive frames agree with each other (constant velocity) but not with the
odometry, the odometry is what failed (KISS-ICP can stall for many frames when it starts without a
velocity at several metres per frame): KISS-ICP is restarted from the current scan with the fixes'
velocity and a new segment starts there. `bootstrap_fixes` extra fixes right after the anchor
make that check possible at the start of every sequence.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from locbench.errors import LocalizerError
from locbench.geometry import orthonormalize_pose, rotation_angle
from locbench.protocols import FitContext, Localizer
from locbench.types import PointCloud, Pose, Sequence, validate_points
from locbench_kiss.config import KissConfig

STATE_VERSION = 1
STATE_FILE = "kiss_state.json"
GLOBAL_DIR = "global"


class KissLocalizer(Localizer):
    """KISS-ICP + GTSAM; `config.fixes=False` is the odometry-only mode (one anchoring fix)."""

    sequential = True
    trains = False

    def __init__(self, config: KissConfig, global_localizer: Localizer):
        """global_localizer: the fix provider (built by the registry from `global_method`)."""
        super().__init__(config)
        if global_localizer is None:
            raise LocalizerError("kiss needs a global localizer: create it with Registry.create('kiss'), "
                                 "which builds `global_method`, or pass one")
        self._global = global_localizer
        self._params: dict[str, float] | None = None
        self._odometry = None
        self._graph = None
        self._diagnostics: dict[str, float | int | str | bool] = {}
        self._start_sequence()

    # -- fitting and state --------------------------------------------------------------------
    def fit(self, map_sequences: list[Sequence], context: FitContext) -> None:
        self._params = self.config.resolved(context.environment_for(map_sequences))
        sub_dir = Path(context.work_dir) / GLOBAL_DIR
        sub_dir.mkdir(parents=True, exist_ok=True)
        self._global.fit(map_sequences, dataclasses.replace(context, work_dir=sub_dir))

    def storage_bytes(self) -> int:
        """The global localizer's state (map + retrieval); KISS-ICP builds its local map online."""
        return int(self._global.storage_bytes()) if self._global is not None else 0

    def save(self, directory: Path) -> None:
        self._require_fitted()
        directory = Path(directory)
        state = {"version": STATE_VERSION, "params": self._params,
                 "global_method": self.config.global_method, "global_config": self.config.global_config}
        (directory / STATE_FILE).write_text(json.dumps(state, indent=2))
        (directory / GLOBAL_DIR).mkdir()
        self._global.save(directory / GLOBAL_DIR)

    def load(self, directory: Path) -> None:
        directory = Path(directory)
        try:
            state = json.loads((directory / STATE_FILE).read_text())
        except (OSError, ValueError) as exc:
            raise LocalizerError(f"{directory}: cannot read the kiss state ({exc})") from exc
        if state.get("version") != STATE_VERSION:
            raise LocalizerError(f"{directory}: kiss state version {state.get('version')} != {STATE_VERSION}")
        self._params = {k: float(v) for k, v in state["params"].items()}
        self._global.load(directory / GLOBAL_DIR)

    def _require_fitted(self) -> None:
        if self._params is None or self._global is None:
            raise LocalizerError("kiss: not fitted (call fit() or load() first)")

    # -- per sequence -------------------------------------------------------------------------
    def _start_sequence(self) -> None:
        self._graph = None
        self._segments: list[tuple[int, Any]] = []  # (first frame, PoseGraph), oldest first
        self._suspect: tuple[int, np.ndarray] | None = None
        self._reanchor_frames: list[int] = []
        self._restart_frames: list[int] = []
        self._recent_fixes: dict[int, np.ndarray] = {}  # frame -> fix (accepted or suspect)
        self._bootstrap_until = -1
        self._odom_poses: list[np.ndarray] = []
        self._online: list[np.ndarray | None] = []
        self._fix_frames: list[int] = []
        self._rejected_fixes: list[int] = []
        self._last_fix_frame: int | None = None
        self._previous_stamp: float | None = None

    def reset(self, sequence: Sequence) -> None:
        self._start_sequence()
        if self._odometry is not None:
            self._odometry.reset()
        self._global.reset(sequence) if self._global is not None else None

    def _ensure_odometry(self):
        if self._odometry is None:
            from locbench_kiss.odometry import KissOdometry
            p = self._params
            self._odometry = KissOdometry(max_range_m=p["max_range_m"], min_range_m=p["min_range_m"],
                                          voxel_size_m=p["voxel_size_m"],
                                          max_num_threads=self.config.max_num_threads,
                                          deskew_baseline_frames=self.config.deskew_baseline_frames)
        return self._odometry

    def _odometry_noise(self, relative: np.ndarray) -> dict[str, float]:
        """Sigmas of one odometry step: a floor plus a share of the distance moved (KISS-ICP errs
        most on long steps and while its local map is young)."""
        cfg = self.config
        step_m = float(np.linalg.norm(relative[:3, 3]))
        return {"rotation_sigma_rad": np.deg2rad(cfg.odometry_sigma_rotation_deg),
                "translation_sigma_m": cfg.odometry_sigma_translation_m + cfg.odometry_sigma_fraction * step_m}

    def _try_fix(self, cloud: PointCloud) -> tuple[np.ndarray | None, str]:
        try:
            pose = self._global.localize(cloud)
        except LocalizerError as exc:
            return None, f"global localizer failed: {exc}"
        diag = self._global.frame_diagnostics()
        if diag.get("converged") is False:
            return None, "global localizer did not converge"
        fitness = diag.get("fitness")
        if isinstance(fitness, (int, float)) and fitness < self.config.fix_min_fitness:
            return None, f"fitness {fitness:.3f} < {self.config.fix_min_fitness}"
        return pose.matrix, ""

    def _add_fix(self, k: int, fix: np.ndarray) -> None:
        cfg = self.config
        self._graph.add_fix(k, fix, rotation_sigma_rad=np.deg2rad(cfg.fix_sigma_rotation_deg),
                            translation_sigma_m=cfg.fix_sigma_translation_m, huber_k=cfg.huber_k)
        self._fix_frames.append(k)
        self._last_fix_frame = k

    def _start_segment(self, first: int, fixes: list[tuple[int, np.ndarray]]) -> None:
        """A new graph over frames first..now, placed by the last fix, with all `fixes` as priors."""
        from locbench_kiss.graph import PoseGraph

        self._graph = PoseGraph()
        self._segments.append((first, self._graph))
        anchor_key, anchor_fix = fixes[-1]
        T_world_odom = anchor_fix @ np.linalg.inv(self._odom_poses[anchor_key])
        for i in range(first, len(self._odom_poses)):
            self._graph.add_initial(i, T_world_odom @ self._odom_poses[i])
            if i > first:
                relative = np.linalg.inv(self._odom_poses[i - 1]) @ self._odom_poses[i]
                self._graph.add_odometry(i - 1, i, relative, **self._odometry_noise(relative))
        for key, fix in fixes:
            self._add_fix(key, fix)
        self._graph.update()

    def _far_apart(self, a: np.ndarray, b: np.ndarray, metres: float, degrees: float) -> bool:
        d = np.linalg.inv(a) @ b
        angle = np.degrees(rotation_angle(d[:3, :3]))
        return bool(np.linalg.norm(d[:3, 3]) > metres or angle > degrees)

    def _fixes_move_steadily(self, k: int) -> bool:
        """Fixes at k-2, k-1, k exist and agree with a constant velocity."""
        fixes = [self._recent_fixes.get(i) for i in (k - 2, k - 1, k)]
        if any(f is None for f in fixes):
            return False
        first, second = np.linalg.inv(fixes[0]) @ fixes[1], np.linalg.inv(fixes[1]) @ fixes[2]
        return not self._far_apart(first, second, self.config.fix_consistency_m, self.config.fix_consistency_deg)

    def _use_fix(self, k: int, fix: np.ndarray, diag: dict, cloud: PointCloud) -> None:
        """Add a fix, hold it as suspect, or re-anchor (see the module doc)."""
        cfg = self.config
        self._recent_fixes = {i: f for i, f in self._recent_fixes.items() if i >= k - 2}
        self._recent_fixes[k] = fix
        if not self._far_apart(self._graph.estimate(k), fix, cfg.fix_gate_m, cfg.fix_gate_deg):
            self._add_fix(k, fix)
            self._graph.update()
            self._suspect = None
            diag["fix"] = True
            return
        if self._suspect is not None:
            k1, fix1 = self._suspect
            odometry = np.linalg.inv(self._odom_poses[k1]) @ self._odom_poses[k]
            if not self._far_apart(np.linalg.inv(fix1) @ fix, odometry, cfg.fix_consistency_m,
                                   cfg.fix_consistency_deg):
                self._start_segment(k1, [(k1, fix1), (k, fix)])
                self._reanchor_frames.append(k)
                self._suspect = None
                diag.update(fix=True, reanchored=True)
                return
        if self._fixes_move_steadily(k):
            velocity = np.linalg.inv(self._recent_fixes[k - 1]) @ fix
            self._odometry.restart(cloud.points, self._odom_poses[k], velocity)
            self._start_segment(k, [(k, fix)])
            self._restart_frames.append(k)
            self._suspect = None
            diag.update(fix=True, odometry_restarted=True)
            return
        self._suspect = (k, fix)
        self._rejected_fixes.append(k)
        diag["fix_rejected"] = "disagrees with the estimate beyond the gate; held as suspect"

    def localize(self, cloud: PointCloud) -> Pose:
        self._require_fitted()
        cfg = self.config
        points = validate_points(cloud.points, source="kiss input scan")  # before any state changes
        k = len(self._odom_poses)
        interval_s = cloud.timestamp - self._previous_stamp if self._previous_stamp is not None else None
        times = cloud.point_times if cfg.deskew else None
        odometry = self._ensure_odometry()
        T_odom = odometry.register(points) if times is None else odometry.register(points, times, interval_s)
        self._previous_stamp = float(cloud.timestamp)
        self._odom_poses.append(T_odom)
        if times is not None and interval_s and k > 0:
            # The global localizer sees the scan deskewed with the odometry's motion over this frame
            # (frame-to-local-map, so steadier than single-shot estimates): its fixes refer to the stamp.
            from locbench.deskew import deskew_cloud

            cloud = deskew_cloud(cloud, np.linalg.inv(self._odom_poses[k - 1]) @ T_odom, interval_s)
        self._online.append(None)
        diag: dict[str, float | int | str | bool] = {"fix": False}
        anchored = self._graph is not None
        if anchored:
            relative = np.linalg.inv(self._odom_poses[k - 1]) @ T_odom
            previous = self._online[k - 1] if self._online[k - 1] is not None else self._graph.estimate(k - 1)
            self._graph.add_initial(k, previous @ relative)
            self._graph.add_odometry(k - 1, k, relative, **self._odometry_noise(relative))
            self._graph.update()
        due, reason = not anchored, "anchor"
        if anchored and cfg.fixes:
            if self._suspect is not None:
                due, reason = True, "suspect"
            elif k <= self._bootstrap_until:
                due, reason = True, "bootstrap"
            elif k - self._last_fix_frame >= cfg.fix_every_frames:
                due, reason = True, "schedule"
            elif cfg.fix_when_position_std_m is not None:
                std = self._graph.position_std_m(k)
                diag["position_std_m"] = round(std, 6)
                if std > cfg.fix_when_position_std_m:
                    due, reason = True, "covariance"
        if due:
            fix, why_not = self._try_fix(cloud)
            diag["fix_reason"] = reason
            if fix is None:
                self._rejected_fixes.append(k)
                diag["fix_rejected"] = why_not
            elif anchored:
                self._use_fix(k, fix, diag, cloud)
            else:
                self._start_segment(0, [(k, fix)])
                self._recent_fixes = {k: fix}
                self._bootstrap_until = k + cfg.bootstrap_fixes
                diag["fix"] = True
        diag["anchored"] = self._graph is not None
        self._diagnostics = diag
        if self._graph is None:
            raise LocalizerError(f"kiss: no absolute fix yet at frame {k} "
                                 f"({diag.get('fix_rejected', 'none accepted')}); the pose in the map is unknown")
        estimate = orthonormalize_pose(self._graph.estimate(k))
        self._online[k] = estimate
        return Pose(estimate)

    # -- outputs ------------------------------------------------------------------------------
    def frame_diagnostics(self) -> dict[str, float | int | str | bool]:
        return dict(self._diagnostics)

    def sequence_outputs(self) -> dict[str, Any]:
        """smoothed_poses (K, 4, 4): final iSAM2 estimate of every frame (NaN when never anchored);
        online_poses (K, 4, 4): what localize() returned (NaN where it raised); odometry_poses
        (K, 4, 4): raw KISS-ICP T_odom_sensor; fix_frames / rejected_fix_frames / reanchor_frames /
        odometry_restart_frames / segment_starts: frame numbers."""
        count = len(self._odom_poses)
        smoothed = np.full((count, 4, 4), np.nan)
        for _, graph in self._segments:  # later segments overwrite the frames they re-anchored
            for key, matrix in graph.all_estimates().items():
                smoothed[key] = orthonormalize_pose(matrix)
        online = np.full((count, 4, 4), np.nan)
        for i, matrix in enumerate(self._online):
            if matrix is not None:
                online[i] = matrix
        return {"smoothed_poses": smoothed, "online_poses": online,
                "odometry_poses": np.array(self._odom_poses).reshape(count, 4, 4),
                "fix_frames": list(self._fix_frames), "rejected_fix_frames": list(self._rejected_fixes),
                "reanchor_frames": list(self._reanchor_frames),
                "odometry_restart_frames": list(self._restart_frames),
                "segment_starts": [first for first, _ in self._segments]}
