"""The pose solver: weighted Kabsch and confidence-weighted RANSAC on known transforms."""

from __future__ import annotations

import numpy as np
import pytest

from locbench.datasets.common import euler_to_rotation
from locbench.metrics import umeyama_alignment
from locbench_scr.ransac import ransac_pose, weighted_kabsch


def _transform(rng: np.random.Generator) -> np.ndarray:
    matrix = np.eye(4)
    matrix[:3, :3] = euler_to_rotation(*rng.uniform(-np.pi, np.pi, 3))
    matrix[:3, 3] = rng.uniform(-200, 200, 3)
    return matrix


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2, -1, 1))))


def test_weighted_kabsch_matches_umeyama_and_ignores_zero_weights():
    rng = np.random.default_rng(0)
    truth = _transform(rng)
    source = rng.uniform(-30, 30, (50, 3))
    target = source @ truth[:3, :3].T + truth[:3, 3] + rng.normal(0, 0.05, (50, 3))
    ours = weighted_kabsch(source[None], target[None], np.ones((1, 50)))[0]
    reference, _ = umeyama_alignment(source, target)
    np.testing.assert_allclose(ours, reference, atol=1e-9)
    corrupted = target.copy()
    corrupted[:10] += 100.0
    weights = np.r_[np.zeros(10), np.ones(40)]
    fitted = weighted_kabsch(source[None], corrupted[None], weights[None])[0]
    expected, _ = umeyama_alignment(source[10:], target[10:])
    np.testing.assert_allclose(fitted, expected, atol=1e-9)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_ransac_recovers_known_transforms_with_half_outliers(seed):
    rng = np.random.default_rng(seed)
    truth = _transform(rng)
    count = 400
    source = rng.uniform(-50, 50, (count, 3)) * [1, 1, 0.1]
    target = source @ truth[:3, :3].T + truth[:3, 3] + rng.normal(0, 0.1, (count, 3))
    outliers = rng.permutation(count)[: count // 2]
    target[outliers] = truth[:3, 3] + rng.uniform(-60, 60, (len(outliers), 3))
    result = ransac_pose(source, target, None, threshold=0.5, hypotheses=256, seed=0)
    assert np.linalg.norm(result.matrix[:3, 3] - truth[:3, 3]) < 0.05
    assert _angle_deg(result.matrix, truth) < 0.1
    is_outlier = np.zeros(count, bool)
    is_outlier[outliers] = True
    assert result.inliers[~is_outlier].mean() > 0.95
    assert result.inliers[is_outlier].mean() < 0.05
    assert 0.45 < result.inlier_ratio < 0.55


def test_weights_steer_the_sampling_past_a_majority_of_outliers():
    """80 % outliers that are consistent with a second, wrong transform: unweighted RANSAC picks
    the majority; weights that mark the true correspondences recover the truth."""
    rng = np.random.default_rng(4)
    truth, decoy = _transform(rng), _transform(rng)
    source = rng.uniform(-40, 40, (300, 3))
    good = np.arange(300) < 60
    target = np.where(good[:, None], source @ truth[:3, :3].T + truth[:3, 3],
                      source @ decoy[:3, :3].T + decoy[:3, 3]) + rng.normal(0, 0.05, (300, 3))
    unweighted = ransac_pose(source, target, None, threshold=0.3, hypotheses=128, seed=0)
    assert np.linalg.norm(unweighted.matrix[:3, 3] - decoy[:3, 3]) < 0.05
    weighted = ransac_pose(source, target, np.where(good, 1.0, 0.01), threshold=0.3,
                           hypotheses=128, seed=0)
    assert np.linalg.norm(weighted.matrix[:3, 3] - truth[:3, 3]) < 0.05
    assert _angle_deg(weighted.matrix, truth) < 0.1


def test_ransac_is_deterministic_and_refuses_too_few_correspondences():
    rng = np.random.default_rng(5)
    source, target = rng.normal(size=(30, 3)), rng.normal(size=(30, 3))
    a = ransac_pose(source, target, None, threshold=0.5, seed=3)
    b = ransac_pose(source, target, None, threshold=0.5, seed=3)
    np.testing.assert_array_equal(a.matrix, b.matrix)
    with pytest.raises(ValueError, match="3 correspondences"):
        ransac_pose(source[:5], target[:5], np.r_[1.0, 1.0, 0, 0, 0], threshold=0.5)


def test_ransac_keeps_its_precision_at_utm_sized_coordinates():
    """Hypotheses are scored in float32 about the targets' centre: a map frame 5,000 km from its
    origin (UTM northing) must not cost precision."""
    rng = np.random.default_rng(6)
    truth = _transform(rng)
    truth[:3, 3] = [4.5e5, 5.4e6, 120.0]
    source = rng.uniform(-30, 30, (300, 3))
    target = source @ truth[:3, :3].T + truth[:3, 3] + rng.normal(0, 0.02, (300, 3))
    result = ransac_pose(source, target, None, threshold=0.1, seed=0)
    assert np.linalg.norm(result.matrix[:3, 3] - truth[:3, 3]) < 0.01
    assert result.inlier_ratio > 0.95
