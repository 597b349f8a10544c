"""Tests of `kiss` / `kiss-odometry` (KISS-ICP + GTSAM) and of the pose-graph adapter."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from locbench.config import build_config, load_yaml
from locbench.errors import LocalizerError
from locbench.protocols import FitContext
from tests.classical.conftest import shared_data_dir
from tests.classical.guesses import OracleFixes

ROOT = Path(__file__).resolve().parents[2]


def planar(x: float, y: float, yaw: float) -> np.ndarray:
    m = np.eye(4)
    m[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    m[:2, 3] = [x, y]
    return m


def smooth_synthetic(fix_every: int | None, outlier_fix: bool = False, huber_k: float | None = 1.345):
    """A 200-frame drive with biased odometry (1 % scale, 0.1 deg/frame yaw bias) in the graph."""
    from locbench_kiss.graph import PoseGraph

    rng = np.random.default_rng(0)
    truth = [planar(1.0 * k, 5 * np.sin(k / 30), 0.0) for k in range(200)]
    for k in range(199):  # heading along the path
        d = truth[k + 1][:2, 3] - truth[k][:2, 3]
        truth[k][:3, :3] = planar(0, 0, np.arctan2(d[1], d[0]))[:3, :3]
    truth[-1][:3, :3] = truth[-2][:3, :3]
    graph = PoseGraph()
    graph.add_initial(0, truth[0])
    graph.add_fix(0, truth[0], rotation_sigma_rad=0.01, translation_sigma_m=0.1, huber_k=huber_k)
    estimate = truth[0]
    for k in range(1, 200):
        rel = np.linalg.inv(truth[k - 1]) @ truth[k]
        noisy = rel @ planar(0.01 * rel[0, 3] + rng.normal(0, 0.01), rng.normal(0, 0.01), np.deg2rad(0.1))
        estimate = estimate @ noisy
        graph.add_initial(k, estimate)
        graph.add_odometry(k - 1, k, noisy, rotation_sigma_rad=np.deg2rad(0.2), translation_sigma_m=0.05)
        if fix_every and k % fix_every == 0:
            fix = truth[k] @ planar(*rng.normal(0, 0.1, 2), 0.0)
            if outlier_fix and k == 100:
                fix = truth[k] @ planar(15.0, -10.0, 0.3)
            graph.add_fix(k, fix, rotation_sigma_rad=0.02, translation_sigma_m=0.2, huber_k=huber_k)
        graph.update()
    smoothed = graph.all_estimates()
    return float(np.mean([np.linalg.norm(smoothed[k][:3, 3] - truth[k][:3, 3]) for k in range(200)]))


def test_pose_graph_fixes_lower_the_error_of_odometry_alone():
    odometry_only = smooth_synthetic(None)
    with_fixes = smooth_synthetic(20)
    assert odometry_only > 2.0  # the biased odometry drifts by metres over 200 m
    assert with_fixes < 0.3 and with_fixes < odometry_only / 5


def test_huber_prior_limits_the_damage_of_an_outlier_fix():
    robust = smooth_synthetic(20, outlier_fix=True, huber_k=1.345)
    gaussian = smooth_synthetic(20, outlier_fix=True, huber_k=None)
    assert robust < 0.5 < gaussian


@pytest.mark.parametrize("name, model", [("kiss", "KissConfig"), ("kiss-odometry", "KissOdometryConfig")])
def test_yaml_config_mirrors_model_defaults(name, model):
    import locbench_kiss.config as config_module

    cls = getattr(config_module, model)
    values = load_yaml(ROOT / "configs" / "localizers" / f"{name}.yaml")
    assert set(values) == set(cls.model_fields)  # every option is written out
    assert build_config(cls, values).model_dump() == cls().model_dump()


def test_registry_lists_kiss_methods_as_sequential():
    from locbench.plugins import get_registry

    registry = get_registry()
    for name, fixes in (("kiss", True), ("kiss-odometry", False)):
        spec = registry.localizer(name)
        loc = registry.create(spec, {})
        assert spec.sequential is True and loc.sequential is True and loc.config.fixes is fixes


def run_kiss(street, fixes: bool, tmp_path: Path, **config):
    from locbench_kiss.config import KissConfig
    from locbench_kiss.localizer import KissLocalizer

    query = street.query_sequence
    oracle = OracleFixes([query], outlier_every=9)
    loc = KissLocalizer(KissConfig(fixes=fixes, **config), global_localizer=oracle)
    loc.fit([street.map_sequence], FitContext(tmp_path))
    loc.reset(query)
    online, diagnostics = [], []
    for frame in query:
        online.append(loc.localize(frame.cloud).matrix)
        diagnostics.append(loc.frame_diagnostics())
    return loc, np.array(online), diagnostics, oracle


def mean_error(poses: np.ndarray, truth: np.ndarray) -> float:
    return float(np.mean(np.linalg.norm(poses[:, :3, 3] - truth[:, :3, 3], axis=1)))


@pytest.mark.slow
def test_gtsam_smoothing_with_fixes_beats_kiss_odometry_alone(street, tmp_path):
    truth = street.query_sequence.frame_poses
    alone, alone_online, _, alone_oracle = run_kiss(street, False, tmp_path / "alone")
    fused, fused_online, diagnostics, fused_oracle = run_kiss(street, True, tmp_path / "fused")
    alone_out, fused_out = alone.sequence_outputs(), fused.sequence_outputs()
    assert alone_oracle.calls == 1 and alone_out["fix_frames"] == [0]
    assert len(fused_out["fix_frames"]) >= len(truth) // 10 and fused_out["fix_frames"][:4] == [0, 1, 2, 12]  # anchor, 2 bootstrap, schedule
    for key in ("smoothed_poses", "online_poses", "odometry_poses"):
        assert fused_out[key].shape == (len(truth), 4, 4) and np.isfinite(fused_out[key]).all()
    assert np.array_equal(fused_out["online_poses"], fused_online)
    odometry_error = mean_error(alone_online, truth)
    online_error = mean_error(fused_online, truth)
    smoothed_error = mean_error(fused_out["smoothed_poses"], truth)
    assert online_error < 0.6 * odometry_error, (online_error, odometry_error)
    assert smoothed_error < online_error, (smoothed_error, online_error)
    reanchors = len(fused_out["reanchor_frames"])  # a re-anchor adds two fixes on one frame
    assert sum(bool(d["fix"]) for d in diagnostics) + reanchors == len(fused_out["fix_frames"])


class ScriptedOdometry:
    """Stands in for KISS-ICP: truth-based T_odom_sensor that loses `jump_m` metres at `break_at`."""

    def __init__(self, truth: np.ndarray, break_at: int, jump_m: float):
        self.truth, self.break_at, self.jump_m, self.k = truth, break_at, jump_m, 0

    def reset(self):
        self.k = 0

    def restart(self, points, T_odom_sensor, velocity):
        raise AssertionError("the odometry kept moving steadily: it must not be restarted")

    def register(self, points):
        pose = np.linalg.inv(self.truth[0]) @ self.truth[self.k]
        if self.k >= self.break_at:
            pose = pose.copy()
            pose[0, 3] += self.jump_m
        self.k += 1
        return pose


def test_broken_odometry_is_re_anchored_by_two_agreeing_fixes_and_outliers_are_gated(street, tmp_path):
    from locbench_kiss.config import KissConfig
    from locbench_kiss.localizer import KissLocalizer

    query = street.query_sequence
    truth = query.frame_poses
    oracle = OracleFixes([query], noise_m=0.05, noise_deg=0.1, outlier_every=4, outlier_m=12.0)
    loc = KissLocalizer(KissConfig(fix_every_frames=5, fix_when_position_std_m=None), global_localizer=oracle)
    loc.fit([street.map_sequence], FitContext(tmp_path))
    loc.reset(query)
    loc._odometry = ScriptedOdometry(truth, break_at=42, jump_m=6.0)
    errors = [np.linalg.norm(loc.localize(f.cloud).translation - f.pose.translation) for f in list(query)[:80]]
    out = loc.sequence_outputs()
    assert len(out["reanchor_frames"]) == 1 and 45 <= out["reanchor_frames"][0] <= 52, out
    assert out["segment_starts"][0] == 0 and out["segment_starts"][1] == out["reanchor_frames"][0] - 1
    assert max(errors[:42]) < 0.5  # the 12 m outlier fixes (every 4th) were gated out
    assert max(errors[55:]) < 0.5 and max(errors[42:45]) > 4  # lost at the break, found again
    smoothed = out["smoothed_poses"]
    assert np.max(np.linalg.norm(smoothed[55:80, :3, 3] - truth[55:80, :3, 3], axis=1)) < 0.5


def test_frames_before_the_first_fix_raise_then_are_back_filled(street, tmp_path):
    from locbench_kiss.config import KissConfig
    from locbench_kiss.localizer import KissLocalizer

    query = street.query_sequence

    class LateOracle(OracleFixes):
        def localize(self, cloud):
            if self.calls < 3:
                self.calls += 1
                raise LocalizerError("no match yet")
            return super().localize(cloud)

    loc = KissLocalizer(KissConfig(), global_localizer=LateOracle([query], noise_m=0.0, noise_deg=0.0))
    with pytest.raises(LocalizerError, match="not fitted"):
        loc.localize(query[0].cloud)
    loc.fit([street.map_sequence], FitContext(tmp_path))
    loc.reset(query)
    for i in range(3):
        with pytest.raises(LocalizerError, match="no absolute fix"):
            loc.localize(query[i].cloud)
        assert loc.frame_diagnostics()["anchored"] is False
    pose = loc.localize(query[3].cloud)
    assert np.linalg.norm(pose.translation - query[3].pose.translation) < 1e-6
    out = loc.sequence_outputs()
    smoothed, odometry = out["smoothed_poses"], out["odometry_poses"]
    assert np.isfinite(smoothed).all() and len(smoothed) == 4
    # With one fix, the back-filled frames are that fix carried back along the odometry.
    for i in range(3):
        carried = pose.matrix @ np.linalg.inv(odometry[3]) @ odometry[i]
        assert np.allclose(smoothed[i], carried, atol=1e-6)
    online = loc.sequence_outputs()["online_poses"]
    assert np.isnan(online[:3]).all() and np.isfinite(online[3]).all()


def test_save_load_and_storage_delegate_to_the_global_localizer(street, tmp_path):
    from locbench_kiss.config import KissConfig
    from locbench_kiss.localizer import KissLocalizer

    class Sized(OracleFixes):
        def storage_bytes(self):
            return 1234

        def save(self, directory):
            (Path(directory) / "oracle.txt").write_text("x")

        def load(self, directory):
            self.loaded_from = Path(directory)

    oracle = Sized([street.query_sequence])
    loc = KissLocalizer(KissConfig(), global_localizer=oracle)
    loc.fit([street.map_sequence], FitContext(tmp_path / "fit"))
    assert loc.storage_bytes() == 1234
    (tmp_path / "state").mkdir()
    loc.save(tmp_path / "state")
    assert (tmp_path / "state" / "global" / "oracle.txt").exists()
    restored = KissLocalizer(KissConfig(), global_localizer=Sized([street.query_sequence]))
    restored.load(tmp_path / "state")
    assert restored._global.loaded_from == tmp_path / "state" / "global"
    restored.reset(street.query_sequence)
    assert np.isfinite(restored.localize(street.query_sequence[0].cloud).matrix).all()


def _kitti_sequence(root: Path, seq: str):
    velodyne = sorted((root / "sequences" / seq / "velodyne").glob("*.bin"))
    tr = next(line for line in (root / "sequences" / seq / "calib.txt").read_text().splitlines()
              if line.startswith("Tr:"))
    T_cam_velo = np.vstack([np.array(tr.split()[1:], dtype=float).reshape(3, 4), [0, 0, 0, 1]])
    cam = np.loadtxt(root / "poses" / f"{seq}.txt").reshape(-1, 3, 4)
    cam = np.concatenate([cam, np.tile([[[0, 0, 0, 1.0]]], (len(cam), 1, 1))], axis=1)
    poses = np.linalg.inv(T_cam_velo) @ cam @ T_cam_velo
    scans = [np.fromfile(p, dtype=np.float32).reshape(-1, 4) for p in velodyne]
    return scans, poses[: len(scans)]


@pytest.mark.shared_data
@pytest.mark.parametrize("seq", ["00", "07"])
def test_kiss_odometry_runs_on_kitti_mini(seq):
    root = shared_data_dir() / "kitti-mini"
    if not (root / "sequences" / seq / "velodyne").is_dir():
        pytest.skip(f"{root} is absent")
    from locbench_kiss.odometry import KissOdometry

    scans, truth = _kitti_sequence(root, seq)
    odometry = KissOdometry(max_range_m=100.0, min_range_m=1.0, voxel_size_m=1.0)
    estimate = np.array([odometry.register(scan) for scan in scans])
    errors = []
    for k in range(1, len(scans)):
        d_est = np.linalg.inv(estimate[k - 1]) @ estimate[k]
        d_true = np.linalg.inv(truth[k - 1]) @ truth[k]
        errors.append(np.linalg.norm(d_est[:3, 3] - d_true[:3, 3]))
    travelled = np.linalg.norm(truth[-1][:3, 3] - truth[0][:3, 3])
    end_error = np.linalg.norm((np.linalg.inv(truth[0]) @ truth[-1])[:3, 3] - estimate[-1][:3, 3])
    assert max(errors) < 0.1, errors
    assert end_error < 0.05 * max(travelled, 1.0), (end_error, travelled)


class StalledOdometry:
    """Stands in for KISS-ICP that stalls at the start (reports no motion) until restarted with a
    velocity, after which it follows the truth."""

    def __init__(self, truth: np.ndarray):
        self.truth, self.k, self.restarted_at, self.base = truth, 0, None, np.eye(4)

    def reset(self):
        self.k, self.restarted_at = 0, None

    def restart(self, points, T_odom_sensor, velocity):
        self.restarted_at, self.base = self.k - 1, np.asarray(T_odom_sensor)
        assert np.linalg.norm(velocity[:3, 3]) > 0.5  # the fixes' velocity: about 1 m per frame

    def register(self, points):
        k, self.k = self.k, self.k + 1
        if self.restarted_at is None:
            return np.eye(4)
        return self.base @ np.linalg.inv(self.truth[self.restarted_at]) @ self.truth[k]


def test_stalled_odometry_is_restarted_from_three_steady_fixes(street, tmp_path):
    from locbench_kiss.config import KissConfig
    from locbench_kiss.localizer import KissLocalizer

    query = street.query_sequence
    oracle = OracleFixes([query], noise_m=0.02, noise_deg=0.05)
    loc = KissLocalizer(KissConfig(fix_gate_m=0.5), global_localizer=oracle)
    loc.fit([street.map_sequence], FitContext(tmp_path))
    loc.reset(query)
    loc._odometry = StalledOdometry(query.frame_poses)
    errors = [np.linalg.norm(loc.localize(f.cloud).translation - f.pose.translation) for f in list(query)[:40]]
    out = loc.sequence_outputs()
    assert out["odometry_restart_frames"] and out["odometry_restart_frames"][0] <= 4, out
    assert max(errors[out["odometry_restart_frames"][0]:]) < 0.3, errors


def _restart_errors(street, velocity_known: bool) -> list[float]:
    from locbench_kiss.odometry import KissOdometry

    query = street.query_sequence
    truth = query.frame_poses
    odometry = KissOdometry(max_range_m=100.0, min_range_m=1.0, voxel_size_m=0.5)
    poses = [odometry.register(query[k].points) for k in range(3)]
    anchor = poses[-1].copy()
    anchor[0, 3] += 3.0  # wherever the lost odometry thought it was: the frame must carry on from it
    velocity = np.linalg.inv(truth[1]) @ truth[2] if velocity_known else np.eye(4)
    odometry.restart(query[2].points, anchor, velocity)
    errors = []
    for k in range(3, 15):
        pose = odometry.register(query[k].points)
        expected = anchor @ np.linalg.inv(truth[2]) @ truth[k]
        errors.append(float(np.linalg.norm(pose[:3, 3] - expected[:3, 3])))
    return errors


def test_kiss_odometry_restart_keeps_its_frame_and_uses_the_velocity(street):
    with_velocity = _restart_errors(street, True)
    from_rest = _restart_errors(street, False)
    assert max(with_velocity) < 0.5 and with_velocity[-1] < 0.05 * 12, with_velocity
    assert with_velocity[-1] < 0.7 * from_rest[-1], (with_velocity, from_rest)


def test_bad_scans_raise_invalid_input_and_leave_the_sequence_untouched(street, tmp_path):
    from locbench.errors import InvalidInputError
    from locbench.types import PointCloud
    from locbench_kiss.config import KissConfig
    from locbench_kiss.localizer import KissLocalizer

    query = street.query_sequence
    loc = KissLocalizer(KissConfig(), global_localizer=OracleFixes([query], noise_m=0.0, noise_deg=0.0))
    loc.fit([street.map_sequence], FitContext(tmp_path))
    loc.reset(query)
    loc.localize(query[0].cloud)
    for bad in (np.zeros((5, 2), np.float32), np.full((5, 3), np.nan, np.float32)):
        with pytest.raises(InvalidInputError):
            loc.localize(PointCloud(bad, 0.1))
    loc.localize(query[1].cloud)
    assert len(loc.sequence_outputs()["odometry_poses"]) == 2
