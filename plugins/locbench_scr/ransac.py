"""Confidence-weighted RANSAC over 3-point hypotheses with a weighted Kabsch refit (numpy only).

Correspondences: source [K, 3] points in the sensor frame, target [K, 3] their predicted world
coordinates, weights [K] >= 0 (reliabilities). The answer is T_world_sensor [4, 4] with
target ~= R @ source + t.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_TRIANGLE_AREA_M2 = 1e-4


def weighted_kabsch(source: np.ndarray, target: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Rigid transforms minimising sum_k w_k |R s_k + t - d_k|^2, batched.

    source, target [H, K, 3]; weights [H, K] (each row with a positive sum). Returns [H, 4, 4]."""
    w = (weights / weights.sum(axis=1, keepdims=True))[:, :, None]             # [H, K, 1]
    mean_s = (w * source).sum(axis=1)
    mean_t = (w * target).sum(axis=1)
    cov = np.swapaxes(w * (target - mean_t[:, None]), 1, 2) @ (source - mean_s[:, None])
    u, _, vt = np.linalg.svd(cov)
    sign = np.sign(np.linalg.det(u @ vt))
    sign[sign == 0] = 1.0
    u[:, :, 2] *= sign[:, None]
    rotation = u @ vt
    out = np.tile(np.eye(4), (len(source), 1, 1))
    out[:, :3, :3] = rotation
    out[:, :3, 3] = mean_t - np.einsum("hij,hj->hi", rotation, mean_s)
    return out


@dataclass(frozen=True)
class RansacResult:
    matrix: np.ndarray      # [4, 4] T_world_sensor
    inliers: np.ndarray     # [K] bool, residual below the threshold under `matrix`
    score: float            # weighted soft inlier count of the winning hypothesis

    @property
    def inlier_ratio(self) -> float:
        return float(self.inliers.mean()) if self.inliers.size else 0.0


def _squared_residuals(transforms: np.ndarray, source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """|R s + t - d|^2 for each transform [H, 4, 4] and correspondence: [H, K] (float32 when the
    inputs are: the hypotheses' scores need no more)."""
    moved = transforms[:, :3, :3] @ source.T + transforms[:, :3, 3:]        # [H, 3, K]
    moved -= target.T[None]
    return (moved * moved).sum(axis=1)  # matmul: 10x einsum's speed here


def _soft_score(squared: np.ndarray, weights: np.ndarray, threshold: float) -> np.ndarray:
    """MSAC-like score: sum of w * max(0, 1 - r^2 / threshold^2) along the last axis."""
    return (weights * np.clip(1.0 - squared / threshold ** 2, 0.0, None)).sum(axis=-1)


def ransac_pose(source: np.ndarray, target: np.ndarray, weights: np.ndarray | None, *,
                threshold: float, hypotheses: int = 256, refinement_steps: int = 2,
                seed: int = 0) -> RansacResult:
    """Sample `hypotheses` triples (each index drawn with probability proportional to its weight),
    fit each by Kabsch, keep the best weighted soft inlier score, then refit on its inliers
    (weighted) and re-score `refinement_steps` times. Deterministic for a given seed. Raises ValueError when
    fewer than 3 correspondences have a positive weight."""
    source = np.asarray(source, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    k = len(source)
    w = np.ones(k) if weights is None else np.asarray(weights, dtype=np.float64)
    positive = np.flatnonzero(w > 0)
    if len(positive) < 3:
        raise ValueError(f"RANSAC needs 3 correspondences with positive weight, got {len(positive)}")
    rng = np.random.default_rng(seed)
    p = w[positive] / w[positive].sum()
    triples = rng.choice(positive, size=(hypotheses, 3), p=p)  # repeats: zero area, scored -inf
    tri_s, tri_t = source[triples], target[triples]
    area = np.linalg.norm(np.cross(tri_s[:, 1] - tri_s[:, 0], tri_s[:, 2] - tri_s[:, 0]), axis=1)
    transforms = weighted_kabsch(tri_s, tri_t, np.ones((hypotheses, 3)))
    centre = target.mean(axis=0)  # float32 scoring, centred: world coordinates may be large (UTM)
    shifted = transforms.copy()
    shifted[:, :3, 3] -= centre
    scores = _soft_score(_squared_residuals(shifted.astype(np.float32), source.astype(np.float32),
                                            (target - centre).astype(np.float32)),
                         w.astype(np.float32), threshold).astype(np.float64)
    scores[area < 2 * MIN_TRIANGLE_AREA_M2] = -np.inf
    best = int(np.argmax(scores))
    matrix, score = transforms[best], float(scores[best])
    for _ in range(refinement_steps):
        squared = _squared_residuals(matrix[None], source, target)[0]
        support = w * np.clip(1.0 - squared / threshold ** 2, 0.0, None)
        if np.count_nonzero(support) < 3:
            break
        refit = weighted_kabsch(source[None], target[None], support[None])[0]
        refit_score = float(_soft_score(_squared_residuals(refit[None], source, target), w, threshold)[0])
        if refit_score < score:
            break
        matrix, score = refit, refit_score
    inliers = _squared_residuals(matrix[None], source, target)[0] < threshold ** 2
    return RansacResult(matrix, inliers, score)
