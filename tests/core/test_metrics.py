"""Metrics against independent computations (scipy Rotation, evo's APE where installed)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from locbench.metrics import (ceil_percent, error_stats, latency_stats, place_recognition_recall, recall_at_thresholds,
                              relative_pose_error, rotation_errors_deg, sequence_stats, translation_errors,
                              umeyama_alignment)


def random_poses(n, seed=0, scale=10.0):
    rng = np.random.default_rng(seed)
    poses = np.repeat(np.eye(4)[None], n, axis=0)
    poses[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    poses[:, :3, 3] = rng.normal(scale=scale, size=(n, 3))
    return poses


def test_rotation_error_matches_scipy_angle():
    a, b = random_poses(50, 1), random_poses(50, 2)
    expected = np.degrees((Rotation.from_matrix(a[:, :3, :3]).inv() * Rotation.from_matrix(b[:, :3, :3])).magnitude())
    np.testing.assert_allclose(rotation_errors_deg(a, b), expected, atol=1e-6)


def test_translation_error_is_euclidean():
    a, b = random_poses(20, 3), random_poses(20, 4)
    np.testing.assert_allclose(translation_errors(a, b), np.linalg.norm(a[:, :3, 3] - b[:, :3, 3], axis=1))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.integers(0, 10_000))
def test_errors_symmetric_bounded_and_zero_on_equal(seed_a, seed_b):
    a, b = random_poses(3, seed_a), random_poses(3, seed_b)
    r_ab, r_ba = rotation_errors_deg(a, b), rotation_errors_deg(b, a)
    np.testing.assert_allclose(r_ab, r_ba, atol=1e-6)
    assert np.all((r_ab >= 0) & (r_ab <= 180 + 1e-9))
    np.testing.assert_allclose(translation_errors(a, b), translation_errors(b, a))
    np.testing.assert_allclose(rotation_errors_deg(a, a), 0, atol=1e-5)
    np.testing.assert_allclose(translation_errors(a, a), 0)


def test_translation_statistics_match_evo_ape():
    evo = pytest.importorskip("evo.core.metrics")
    from evo.core.trajectory import PosePath3D

    est, gt = random_poses(40, 5), random_poses(40, 6)
    ape = evo.APE(evo.PoseRelation.translation_part)
    ape.process_data((PosePath3D(poses_se3=list(gt)), PosePath3D(poses_se3=list(est))))
    ours = error_stats(translation_errors(est, gt))
    evo_stats = ape.get_all_statistics()
    assert ours["rmse"] == pytest.approx(evo_stats["rmse"])
    assert ours["mean"] == pytest.approx(evo_stats["mean"])
    assert ours["median"] == pytest.approx(evo_stats["median"])


def test_recall_counts_failures_as_misses():
    recall = recall_at_thresholds(np.array([0.1, 0.4, 0.1, np.nan]), np.array([1.0, 1.0, 20.0, np.nan]),
                                  np.array([True, True, True, False]), [(0.25, 2.0), (0.5, 5.0)])
    assert recall == {"0.25m_2deg": 0.25, "0.5m_5deg": 0.5}


def test_sequence_stats_keeps_failed_frames_visible():
    gt = random_poses(4, 7)
    est = gt.copy()
    est[0, 0, 3] += 1.0
    stats = sequence_stats(estimated=est, ground_truth=gt, succeeded=np.array([True, True, True, False]),
                           latencies_ms=np.array([1.0, 2.0, 3.0, 4.0]), reasons=["", "", "", "timeout"])
    assert stats["frames"] == 4 and stats["failed_frames"] == 1
    assert stats["failure_reasons"] == {"timeout": 1}
    assert stats["translation_error_m"]["max"] == pytest.approx(1.0)
    assert stats["recall"]["5m_10deg"] == pytest.approx(0.75)
    assert stats["latency_ms"]["p50"] == pytest.approx(2.5)


def test_latency_stats_and_rate():
    stats, hz = latency_stats(np.array([10.0, 10.0, 10.0, 50.0]))
    assert stats["p50"] == 10.0 and stats["mean"] == 20.0 and hz == pytest.approx(50.0)


def test_place_recognition_recall_protocol():
    map_positions = np.array([[0, 0, 0], [100, 0, 0], [200, 0, 0]], float)
    queries = np.array([[1, 0, 0], [99, 0, 0], [1000, 0, 0]], float)  # the last has no true neighbour
    candidates = [np.array([[0, 0, 0], [100, 0, 0]]), np.array([[200, 0, 0], [100, 0, 0]]), None]
    pr = place_recognition_recall(candidates, queries, map_positions, radius_m=25, ns=(1, 2))
    assert pr["queries"] == 2
    assert pr["recall@1"] == 0.5 and pr["recall@N"]["2"] == 1.0


def test_rpe_is_zero_for_a_perfect_trajectory_and_sees_drift():
    gt = np.repeat(np.eye(4)[None], 30, axis=0)
    gt[:, 0, 3] = np.arange(30.0)
    assert relative_pose_error(gt, gt, [5.0])["5m"]["translation_pct"] == pytest.approx(0.0)
    drift = gt.copy()
    drift[:, 0, 3] *= 1.1  # 10 % too far
    assert relative_pose_error(drift, gt, [5.0])["5m"]["translation_pct"] == pytest.approx(10.0)


def test_umeyama_recovers_a_rigid_transform():
    rng = np.random.default_rng(0)
    src = rng.normal(size=(50, 3))
    true = np.eye(4)
    true[:3, :3] = Rotation.from_euler("zyx", [30, 10, -5], degrees=True).as_matrix()
    true[:3, 3] = [1, 2, 3]
    dst = src @ true[:3, :3].T + true[:3, 3]
    found, scale = umeyama_alignment(src, dst)
    np.testing.assert_allclose(found, true, atol=1e-9)
    assert scale == 1.0


# ------------------------------------------------------------------ edges that change the numbers

def test_single_poses_and_bad_shapes():
    a, b = np.eye(4), np.eye(4)
    b[:3, 3] = [3.0, 4.0, 0.0]
    np.testing.assert_allclose(translation_errors(a, b), [5.0])  # one 4x4 is a stack of one
    np.testing.assert_allclose(rotation_errors_deg(a, b), [0.0])
    with pytest.raises(ValueError, match=r"poses must have shape \(K, 4, 4\), got \(2, 3, 4\)"):
        translation_errors(np.zeros((2, 3, 4)), np.zeros((2, 3, 4)))


def test_non_finite_statistics_are_none_not_nan():
    with np.errstate(invalid="ignore"):
        stats = error_stats(np.array([1.0, np.inf]))
    assert stats == dict.fromkeys(("mean", "median", "rmse", "p90", "p95", "max"))  # JSON has no inf


def test_recall_thresholds_are_inclusive_and_empty_input_is_none():
    recall = recall_at_thresholds(np.array([0.25, 0.25, 0.2]), np.array([2.0, 2.5, 2.0]),
                                  np.array([True, True, True]), [(0.25, 2.0)])
    assert recall == {"0.25m_2deg": pytest.approx(2 / 3)}  # exactly on both limits counts
    assert recall_at_thresholds(np.array([]), np.array([]), np.array([], bool), [(1.0, 1.0)]) == {"1m_1deg": None}


def test_latency_rate_of_sub_millisecond_and_zero_latencies():
    stats, hz = latency_stats(np.array([0.5, 0.5]))
    assert hz == pytest.approx(2000.0)
    stats, hz = latency_stats(np.array([0.0, 0.0]))
    assert stats["mean"] == 0.0 and hz is None


def test_place_recognition_edges():
    map_positions = np.array([[0, 0, 0], [100, 0, 0], [200, 0, 0]], float)
    # an unanswerable query first must not stop the others from counting
    queries = np.array([[1000, 0, 0], [1, 0, 0], [99, 0, 0]], float)
    candidates = [None, np.array([[0, 0, 0]]), np.array([[200, 0, 0]])]
    pr = place_recognition_recall(candidates, queries, map_positions, radius_m=25, ns=(1,))
    assert pr["queries"] == 2 and pr["recall@1"] == 0.5
    assert pr["one_percent_n"] == 1 and pr["recall@1%"] == 0.5  # a small map: N = 1
    # recall@1 is only reported when 1 is among the Ns (or is 1 % of the map)
    big = np.c_[np.arange(400) * 100.0, np.zeros((400, 2))]
    pr = place_recognition_recall([big[:5]], big[:1], big, radius_m=25, ns=(5,))
    assert pr["recall@1"] is None and pr["recall@N"] == {"5": 1.0} and pr["one_percent_n"] == 4


def test_rpe_stays_finite_when_rounding_leaves_the_arccos_domain():
    n = 40
    gt = np.repeat(np.eye(4)[None], n, axis=0)
    gt[:, :3, :3] = Rotation.random(n, random_state=5).as_matrix()
    gt[:, 0, 3] = np.arange(n)
    # the same attitudes through a quaternion round trip: equal up to rounding, so some relative
    # errors have a trace a hair above 3
    est = gt.copy()
    est[:, :3, :3] = Rotation.from_quat(Rotation.from_matrix(gt[:, :3, :3]).as_quat()).as_matrix()
    rpe = relative_pose_error(est, gt, [1.0])["1m"]
    assert rpe["rotation_deg_per_m"] == pytest.approx(0.0, abs=1e-5)
    # half turns: the second pair's relative error has (trace - 1) / 2 a hair below -1 (checked)
    axis = np.array([0.412, 1.043, -0.129])
    half_turn = Rotation.from_rotvec(np.pi * axis / np.linalg.norm(axis)).as_matrix()
    line = np.repeat(np.eye(4)[None], 3, axis=0)
    line[:, 0, 3] = [0.0, 1.0, 2.0]
    flipped = line.copy()
    flipped[1, :3, :3] = half_turn
    second = np.linalg.inv(np.linalg.inv(line[1]) @ line[2]) @ (np.linalg.inv(flipped[1]) @ flipped[2])
    assert (np.trace(second[:3, :3]) - 1.0) / 2.0 < -1.0
    rpe = relative_pose_error(flipped, line, [1.0])["1m"]
    assert rpe["pairs"] == 2 and rpe["rotation_deg_per_m"] == pytest.approx(180.0)


def test_umeyama_input_checks():
    rng = np.random.default_rng(0)
    three = rng.normal(size=(3, 3))
    found, _ = umeyama_alignment(three, three + 1.0)  # three points are enough
    np.testing.assert_allclose(found[:3, 3], [1.0, 1.0, 1.0], atol=1e-9)
    for x, y in [(rng.normal(size=(5, 3)), rng.normal(size=(4, 3))), (rng.normal(size=(5, 2)),) * 2,
                 (rng.normal(size=(2, 3)),) * 2, (rng.normal(size=(5, 3, 1)),) * 2]:
        with pytest.raises(ValueError, match=r"^umeyama_alignment needs two \(K, 3\) arrays with K >= 3$"):
            umeyama_alignment(x, y)


def test_sequence_stats_reasons_rate_and_rpe():
    gt = random_poses(5, 8)
    ok = np.array([True, False, True, False, True])
    stats = sequence_stats(estimated=gt, ground_truth=gt, succeeded=ok, latencies_ms=np.full(5, 4.0),
                           reasons=["", "", "", "", ""], rpe_distances_m=[1.0])
    assert stats["failure_reasons"] == {"unknown": 2}
    assert stats["hz"] == pytest.approx(250.0)
    assert "rpe" not in stats  # RPE needs every frame
    line = np.repeat(np.eye(4)[None], 2, axis=0)
    line[1, 0, 3] = 2.0
    drift = line.copy()
    drift[1, 0, 3] = 2.2
    stats = sequence_stats(estimated=drift, ground_truth=line, succeeded=np.ones(2, bool), latencies_ms=np.ones(2),
                           rpe_distances_m=[1.0])
    assert stats["rpe"] == {"1m": {"pairs": 1, "translation_pct": pytest.approx(10.0), "rotation_deg_per_m": 0.0}}
    assert "rpe" not in sequence_stats(estimated=drift, ground_truth=line, succeeded=np.ones(2, bool),
                                       latencies_ms=np.ones(2))


@pytest.mark.parametrize("n, percent, expected", [(250, 1, 3), (50, 1, 1), (0, 1, 1), (1000, 2.5, 25), (101, 1, 2)])
def test_ceil_percent(n, percent, expected):
    assert ceil_percent(n, percent) == expected
