"""Independent oracles for the conventions every published number rests on.

Each expectation here comes from outside the code under test: scipy's Rotation, evo, a value typed
from the datasets' documentation (docs/datasets.md, NOTES.md), or a figure worked out by hand in the
comment next to it. None is computed by the function it checks.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from locbench.datasets.common import euler_to_rotation, xyzrpy_to_matrix
from locbench.metrics import (error_stats, latency_stats, place_recognition_recall, relative_pose_error,
                              rotation_errors_deg, sequence_stats, umeyama_alignment)
from locbench_baselines.mean_pose import mean_pose

from tests.oracles import NCLT_BODY_TO_VELODYNE_DEG, OXFORD_INS, OXFORD_VELODYNE_LEFT, scipy_rzryrx, scipy_xyzrpy

angles = st.floats(-math.pi, math.pi, allow_nan=False)


# ------------------------------------------------------------------------------- Euler / xyzrpy

@settings(max_examples=60, deadline=None)
@given(angles, angles, angles)
def test_euler_is_rz_ry_rx_as_scipy_has_it(roll, pitch, yaw):
    np.testing.assert_allclose(euler_to_rotation(roll, pitch, yaw), scipy_rzryrx(roll, pitch, yaw), atol=1e-12)
    # the same rotation read as extrinsic x, then y, then z (fixed axes)
    np.testing.assert_allclose(euler_to_rotation(roll, pitch, yaw),
                               Rotation.from_euler("xyz", [roll, pitch, yaw]).as_matrix(), atol=1e-12)


@pytest.mark.parametrize("rpy, expected", [
    # yaw +90 deg: forward (x) turns to the left (y) in a z-up frame, to the east in NED
    ((0, 0, 90), [[0, -1, 0], [1, 0, 0], [0, 0, 1]]),
    # pitch +90 deg: forward (x) turns to -z (up in NED: the nose rises)
    ((0, 90, 0), [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]),
    # roll +90 deg: y turns to z
    ((90, 0, 0), [[1, 0, 0], [0, 0, -1], [0, 1, 0]]),
    # roll 90 then yaw 90 (Rz Rx): z -> -y -> +x; the other order (Rx Rz) would keep z -> -y
    ((90, 0, 90), [[0, 0, 1], [1, 0, 0], [0, 1, 0]]),
    # pitch 90 then yaw 90 (Rz Ry): x -> -z stays -z, z -> x -> y
    ((0, 90, 90), [[0, -1, 0], [0, 0, 1], [-1, 0, 0]]),
])
def test_euler_by_hand(rpy, expected):
    roll, pitch, yaw = np.radians(rpy)
    np.testing.assert_allclose(euler_to_rotation(roll, pitch, yaw), expected, atol=1e-12)


def test_xyzrpy_puts_translation_and_rotation_where_they_belong():
    m = xyzrpy_to_matrix([1.5, -2.0, 3.25, 0.0, 0.0, math.pi / 2])
    np.testing.assert_allclose(m, [[0, -1, 0, 1.5], [1, 0, 0, -2.0], [0, 0, 1, 3.25], [0, 0, 0, 1]], atol=1e-12)


def test_loader_extrinsics_are_the_documented_values():
    """The loaders' constants against the values typed (in tests/oracles.py) from the documentation."""
    from locbench.datasets.nclt import BODY_TO_VELODYNE
    from locbench.datasets.oxford import INS_EXTRINSICS, VELODYNE_LEFT_EXTRINSICS

    assert VELODYNE_LEFT_EXTRINSICS == OXFORD_VELODYNE_LEFT
    assert INS_EXTRINSICS == OXFORD_INS
    np.testing.assert_allclose(BODY_TO_VELODYNE[:3], NCLT_BODY_TO_VELODYNE_DEG[:3])
    np.testing.assert_allclose(np.degrees(BODY_TO_VELODYNE[3:]), NCLT_BODY_TO_VELODYNE_DEG[3:], atol=1e-12)


@pytest.mark.parametrize("xyzrpy", [OXFORD_VELODYNE_LEFT, OXFORD_INS])
def test_oxford_extrinsics_match_scipy(xyzrpy):
    x, y, z, roll, pitch, yaw = xyzrpy
    m = xyzrpy_to_matrix(xyzrpy)
    np.testing.assert_allclose(m[:3, :3], scipy_rzryrx(roll, pitch, yaw), atol=1e-12)
    np.testing.assert_allclose(m[:3, 3], [x, y, z])


def test_nclt_body_to_velodyne_matches_scipy_and_points_the_lidar_sideways():
    x, y, z, *rpy_deg = NCLT_BODY_TO_VELODYNE_DEG
    m = xyzrpy_to_matrix([x, y, z, *np.radians(rpy_deg)])
    expected = Rotation.from_euler("ZYX", rpy_deg[::-1], degrees=True).as_matrix()
    np.testing.assert_allclose(m[:3, :3], expected, atol=1e-12)
    # yaw -90.7 deg: the velodyne's x axis points along the body's -y, to within 1 deg
    assert np.degrees(np.arccos(m[:3, 0] @ [0, -1, 0])) < 1.0


# ------------------------------------------------------------------- the loaders' file conventions

QUARTER_TURN_ABOUT_Z_AT_123 = np.array([[0, -1, 0, 1], [1, 0, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1.0]])


def test_pose_file_lines_typed_by_hand(tmp_path):
    from locbench.posefiles import read_pose_file

    # TUM: t tx ty tz qx qy qz qw (x, y, z, w order: w LAST); a quarter turn about z
    tum = tmp_path / "tum.txt"
    tum.write_text("# timestamp tx ty tz qx qy qz qw\n1.5 1 2 3 0 0 0.7071067811865476 0.7071067811865476\n")
    poses, stamps, fmt = read_pose_file(tum)
    assert fmt == "tum" and stamps.tolist() == [1.5]
    np.testing.assert_allclose(poses[0], QUARTER_TURN_ABOUT_Z_AT_123, atol=1e-12)
    # KITTI: the 3x4 matrix row by row
    kitti = tmp_path / "kitti.txt"
    kitti.write_text("0 -1 0 1 1 0 0 2 0 0 1 3\n")
    poses, stamps, fmt = read_pose_file(kitti)
    assert fmt == "kitti" and stamps is None
    np.testing.assert_array_equal(poses[0], QUARTER_TURN_ABOUT_Z_AT_123)


def test_oxford_ins_and_nclt_ground_truth_rows_typed_by_hand(tmp_path):
    from locbench.datasets.nclt import read_ground_truth
    from locbench.datasets.oxford import read_ins

    ins = tmp_path / "ins.csv"
    ins.write_text("timestamp,ins_status,latitude,longitude,altitude,northing,easting,down,utm_zone,"
                   "velocity_north,velocity_east,velocity_down,roll,pitch,yaw\n"
                   "1547120000123456,INS_SOLUTION_GOOD,51.76,-1.26,110.2,5735000.5,620000.25,-110.2,30U,"
                   "1,2,0,0.1,-0.2,1.0\n")
    stamps, poses = read_ins(ins)
    assert stamps[0] == pytest.approx(1547120000.123456)  # microseconds -> seconds
    # world = (northing, easting, down); R = Rz(yaw) Ry(pitch) Rx(roll)
    np.testing.assert_allclose(poses[0], scipy_xyzrpy(5735000.5, 620000.25, -110.2, 0.1, -0.2, 1.0), atol=1e-9)
    gt = tmp_path / "groundtruth_2012-01-22.csv"
    gt.write_text("1326030975726043,-0.5,1.25,0.3,0.02,-0.01,2.5\n")
    stamps, poses = read_ground_truth(gt)
    assert stamps[0] == pytest.approx(1326030975.726043)
    np.testing.assert_allclose(poses[0], scipy_xyzrpy(-0.5, 1.25, 0.3, 0.02, -0.01, 2.5), atol=1e-12)


# ----------------------------------------------------------------------------- error statistics

def test_error_stats_by_hand():
    # values 1..10: mean 5.5, median 5.5, rmse sqrt(385 / 10); numpy's linear percentile puts
    # p90 at rank 0.9 * 9 = 8.1 -> 9.1 and p95 at rank 8.55 -> 9.55
    stats = error_stats(np.arange(1.0, 11.0))
    assert stats == pytest.approx({"mean": 5.5, "median": 5.5, "rmse": math.sqrt(38.5), "p90": 9.1,
                                   "p95": 9.55, "max": 10.0})
    assert error_stats(np.array([])) == dict.fromkeys(("mean", "median", "rmse", "p90", "p95", "max"))


def test_latency_stats_by_hand():
    # 0, 10, ..., 100 ms: percentile p sits at p % of the range
    stats, hz = latency_stats(np.r_[np.arange(0.0, 101.0, 10.0), np.nan])
    assert stats == pytest.approx({"mean": 50.0, "p50": 50.0, "p90": 90.0, "p95": 95.0, "p99": 99.0})
    assert hz == pytest.approx(20.0)
    assert latency_stats(np.array([np.nan])) == (dict.fromkeys(("mean", "p50", "p90", "p95", "p99")), None)


def test_rotation_error_by_hand():
    # yaw 10 deg against yaw -20 deg: 30 deg apart; 170 against -170 about the same axis: 20 deg
    a = np.stack([xyzrpy_to_matrix([0, 0, 0, 0, 0, math.radians(d)]) for d in (10, 170, 0)])
    b = np.stack([xyzrpy_to_matrix([0, 0, 0, 0, 0, math.radians(d)]) for d in (-20, -170, 0)])
    b[2, :3, :3] = Rotation.from_rotvec([0, math.pi, 0]).as_matrix()  # a half turn: 180 deg
    np.testing.assert_allclose(rotation_errors_deg(a, b), [30.0, 20.0, 180.0], atol=1e-9)


def test_sequence_stats_errors_and_recall_by_hand():
    gt = np.repeat(np.eye(4)[None], 4, axis=0)
    est = gt.copy()
    est[:, 0, 3] = [0.1, 0.3, 2.0, 0.0]  # metres off along x
    est[1, :3, :3] = Rotation.from_euler("z", 3, degrees=True).as_matrix()
    stats = sequence_stats(estimated=est, ground_truth=gt, succeeded=np.array([True, True, True, False]),
                           latencies_ms=np.ones(4), reasons=["", "", "", "error"],
                           thresholds=[(0.25, 2.0), (0.5, 5.0), (0.5, 2.0), (5.0, 10.0)])
    assert stats["translation_error_m"]["mean"] == pytest.approx(0.8)
    assert stats["translation_error_m"]["median"] == pytest.approx(0.3)
    assert stats["rotation_error_deg"]["max"] == pytest.approx(3.0)
    # of 4 frames: 1 within 0.25 m / 2 deg; 2 within 0.5 m / 5 deg; 1 within 0.5 m / 2 deg (the
    # second frame is 3 deg off); 3 within 5 m; the failed frame misses everywhere
    assert stats["recall"] == pytest.approx({"0.25m_2deg": 0.25, "0.5m_5deg": 0.5, "0.5m_2deg": 0.25,
                                             "5m_10deg": 0.75})


# ------------------------------------------------------------------------ place recognition

def test_recall_at_one_percent_uses_one_percent_of_the_map():
    # 400 map frames 100 m apart on a line: 1 % is N = 4 candidates
    map_positions = np.c_[np.arange(400) * 100.0, np.zeros((400, 2))]
    queries = map_positions[:3] + [1.0, 0, 0]
    wrong = map_positions[200]
    # the true place at rank 4 (counts at 1 %), at rank 5 (does not), at rank 1
    candidates = [np.stack([wrong] * 3 + [map_positions[0]] + [wrong] * 20),
                  np.stack([wrong] * 4 + [map_positions[1]] + [wrong] * 20),
                  np.stack([map_positions[2]] + [wrong] * 24)]
    pr = place_recognition_recall(candidates, queries, map_positions, radius_m=25.0, ns=(1, 5, 25))
    assert pr["one_percent_n"] == 4 and pr["queries"] == 3
    assert pr["recall@1%"] == pytest.approx(2 / 3)
    assert pr["recall@1"] == pytest.approx(1 / 3)
    assert pr["recall@N"] == pytest.approx({"1": 1 / 3, "5": 1.0, "25": 1.0})
    assert pr["radius_m"] == 25.0


def test_place_recognition_radius_is_inclusive_and_a_failure_is_a_miss():
    map_positions = np.array([[0.0, 0, 0], [50.0, 0, 0], [500.0, 0, 0]])
    queries = np.array([[10.0, 0, 0], [40.0, 0, 0], [10.0, 0, 0]])
    candidates = [np.array([[0.0, 0, 0]]), np.array([[50.0, 0, 0]]), None]  # 10 m and 10 m away
    pr = place_recognition_recall(candidates, queries, map_positions, radius_m=10.0, ns=(1,))
    assert pr["queries"] == 3 and pr["recall@1"] == pytest.approx(2 / 3)
    # a query 10.5 m from its nearest map frame cannot be answered: left out
    pr = place_recognition_recall([None], np.array([[60.5, 0, 0]]), map_positions, radius_m=10.0, ns=(1,))
    assert pr["queries"] == 0 and pr["recall@1"] is None and pr["recall@1%"] is None


# -------------------------------------------------------------------------------------- RPE

def _grid_walk(n: int, seed: int) -> np.ndarray:
    """Ground truth with 1 m axis-aligned steps (path lengths exact in floating point), random
    attitudes: every d-metre pair is (i, i + d), for us and for evo."""
    rng = np.random.default_rng(seed)
    steps = np.eye(3)[rng.integers(0, 2, n - 1)] * rng.choice([-1.0, 1.0], (n - 1, 1))
    poses = np.repeat(np.eye(4)[None], n, axis=0)
    poses[:, :3, 3] = np.r_[np.zeros((1, 3)), np.cumsum(steps, axis=0)]
    poses[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    return poses


def _perturbed(poses: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = poses.copy()
    noise = Rotation.from_rotvec(rng.normal(scale=0.05, size=(len(poses), 3))).as_matrix()
    out[:, :3, :3] = poses[:, :3, :3] @ noise
    out[:, :3, 3] += rng.normal(scale=0.2, size=(len(poses), 3))
    return out


@pytest.mark.parametrize("delta_m", [1, 5])
def test_rpe_matches_evo(delta_m):
    evo_metrics = pytest.importorskip("evo.core.metrics")
    from evo.core.trajectory import PosePath3D

    gt = _grid_walk(40, seed=3)
    est = _perturbed(gt, seed=4)
    ours = relative_pose_error(est, gt, [float(delta_m)])[f"{delta_m:g}m"]
    data = (PosePath3D(poses_se3=list(gt)), PosePath3D(poses_se3=list(est)))
    per_pair = {}
    for relation in (evo_metrics.PoseRelation.translation_part, evo_metrics.PoseRelation.rotation_angle_deg):
        # pairs picked on the true path, as ours are
        rpe = evo_metrics.RPE(relation, delta=delta_m, delta_unit=evo_metrics.Unit.meters, all_pairs=True,
                              pairs_from_reference=True, rel_delta_tol=1e-6)
        rpe.process_data(data)
        per_pair[relation] = rpe.error
    assert ours["pairs"] == len(per_pair[evo_metrics.PoseRelation.translation_part]) == 40 - delta_m
    assert ours["translation_pct"] == pytest.approx(
        100.0 * np.mean(per_pair[evo_metrics.PoseRelation.translation_part]) / delta_m)
    assert ours["rotation_deg_per_m"] == pytest.approx(
        np.mean(per_pair[evo_metrics.PoseRelation.rotation_angle_deg]) / delta_m)


def test_rpe_by_hand():
    # 21 poses 1 m apart along x. Truth turns 1 deg per metre, the estimate 2 deg per metre and
    # runs 10 % long: over 5 m the relative motion is 5 deg off (1 deg/m) and, with the truth's
    # heading undone, the estimate's end point is off by |R(5 deg) * 5.5 - 5|-ish; we check the
    # rotation exactly and the translation against the planar formula below.
    n, d = 21, 5.0
    gt = np.repeat(np.eye(4)[None], n, axis=0)
    est = gt.copy()
    for i in range(n):
        gt[i, :3, :3] = Rotation.from_euler("z", i, degrees=True).as_matrix()
        est[i, :3, :3] = Rotation.from_euler("z", 2 * i, degrees=True).as_matrix()
    gt[:, 0, 3] = np.arange(n)
    est[:, 0, 3] = 1.1 * np.arange(n)
    rpe = relative_pose_error(est, gt, [d])["5m"]
    assert rpe["pairs"] == n - 5
    assert rpe["rotation_deg_per_m"] == pytest.approx(1.0)
    # pair (i, i+5): rel_gt = (R(5), R(-i) [5, 0]); rel_est = (R(10), R(-2i) [5.5, 0]);
    # error translation = R(-5) (R(-2i) [5.5, 0] - R(-i) [5, 0]), its norm is
    # |5.5 R(-i) [1, 0] - 5 [1, 0]| = sqrt(5.5^2 + 5^2 - 2 * 5.5 * 5 cos(i deg))
    expected = np.mean([math.sqrt(5.5 ** 2 + 25 - 55 * math.cos(math.radians(i))) for i in range(n - 5)])
    assert rpe["translation_pct"] == pytest.approx(100 * expected / d)
    assert relative_pose_error(est, gt, [100.0])["100m"] == {"pairs": 0, "translation_pct": None,
                                                            "rotation_deg_per_m": None}


# --------------------------------------------------------------------------------- Umeyama

def _evo_umeyama(source, target, with_scale):
    geometry = pytest.importorskip("evo.core.geometry")
    r, t, c = geometry.umeyama_alignment(source.T, target.T, with_scale)
    return r, t, c


@pytest.mark.parametrize("with_scale", [False, True])
def test_umeyama_matches_evo_on_noisy_points(with_scale):
    rng = np.random.default_rng(7)
    src = rng.normal(scale=5.0, size=(60, 3))
    rotation = Rotation.random(random_state=8).as_matrix()
    dst = 2.5 * src @ rotation.T + [3.0, -1.0, 0.5] + rng.normal(scale=0.3, size=src.shape)
    found, scale = umeyama_alignment(src, dst, with_scale=with_scale)
    r, t, c = _evo_umeyama(src, dst, with_scale)
    np.testing.assert_allclose(found[:3, :3], r, atol=1e-9)
    np.testing.assert_allclose(found[:3, 3], t, atol=1e-9)
    assert scale == pytest.approx(c)
    np.testing.assert_allclose(found[3], [0, 0, 0, 1])


def test_umeyama_recovers_scale_exactly():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(20, 3))
    rotation = Rotation.from_euler("ZYX", [40, -10, 5], degrees=True).as_matrix()
    found, scale = umeyama_alignment(src, 0.5 * src @ rotation.T + [1, 2, 3], with_scale=True)
    assert scale == pytest.approx(0.5)
    np.testing.assert_allclose(found[:3, :3], rotation, atol=1e-9)
    np.testing.assert_allclose(found[:3, 3], [1, 2, 3], atol=1e-9)


def test_umeyama_never_answers_a_reflection():
    # the target is the source mirrored in z (det -1): the best proper rotation is not the mirror
    rng = np.random.default_rng(2)
    src = rng.normal(size=(30, 3)) * [3.0, 2.0, 1.0]
    dst = src * [1.0, 1.0, -1.0]
    for with_scale in (False, True):
        found, scale = umeyama_alignment(src, dst, with_scale=with_scale)
        assert np.linalg.det(found[:3, :3]) == pytest.approx(1.0)
        r, t, c = _evo_umeyama(src, dst, with_scale)
        np.testing.assert_allclose(found[:3, :3], r, atol=1e-9)
        np.testing.assert_allclose(found[:3, 3], t, atol=1e-9)
        assert scale == pytest.approx(c)


# ------------------------------------------------------------------------------- mean-pose

def test_mean_pose_rotation_is_the_chordal_mean():
    rotations = Rotation.from_euler("ZYX", [[80, 5, 0], [100, -5, 3], [95, 0, -2], [70, 2, 1]], degrees=True)
    poses = np.repeat(np.eye(4)[None], 4, axis=0)
    poses[:, :3, :3] = rotations.as_matrix()
    poses[:, :3, 3] = [[0, 0, 0], [2, 0, 0], [4, 2, 0], [2, 2, 4]]
    mean = mean_pose(poses)
    # scipy's Rotation.mean is the chordal L2 mean too (the rotation nearest the summed matrices)
    np.testing.assert_allclose(mean[:3, :3], rotations.mean().as_matrix(), atol=1e-9)
    np.testing.assert_allclose(mean[:3, 3], [2, 1, 1])
    # two yaws 80 and 100 deg: the mean is 90 deg
    pair = poses[:2].copy()
    pair[:, :3, :3] = Rotation.from_euler("z", [[80], [100]], degrees=True).as_matrix()
    np.testing.assert_allclose(mean_pose(pair)[:3, :3], Rotation.from_euler("z", 90, degrees=True).as_matrix(),
                               atol=1e-12)
