"""Adapter over GTSAM 4.3: an incremental (iSAM2) pose graph of T_world_sensor poses.

Keys are frame indices. Sigmas: rotation in radians, translation in metres, GTSAM's tangent order
(rotation first). Odometry enters as BetweenFactorPose3 (T_i^-1 T_j), absolute fixes as robust
(Huber) PriorFactorPose3. Factors and initial values are buffered until `update()`.
"""

from __future__ import annotations

import gtsam
import numpy as np


def _noise(rotation_sigma_rad: float, translation_sigma_m: float):
    sigmas = np.array([rotation_sigma_rad] * 3 + [translation_sigma_m] * 3, dtype=np.float64)
    return gtsam.noiseModel.Diagonal.Sigmas(sigmas)


def _pose(matrix: np.ndarray) -> gtsam.Pose3:
    return gtsam.Pose3(np.asarray(matrix, dtype=np.float64))


class PoseGraph:
    """iSAM2 smoother over frame poses; `estimate(k)` is the current (online) estimate of frame k."""

    def __init__(self, *, relinearize_threshold: float = 0.01, relinearize_skip: int = 1):
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(relinearize_threshold)
        params.relinearizeSkip = relinearize_skip
        self._isam = gtsam.ISAM2(params)
        self._factors = gtsam.NonlinearFactorGraph()
        self._values = gtsam.Values()
        self._keys: list[int] = []

    @property
    def keys(self) -> list[int]:
        """Frame indices in the graph (after update), in insertion order."""
        return list(self._keys)

    def add_initial(self, key: int, T_world_sensor: np.ndarray) -> None:
        self._values.insert(key, _pose(T_world_sensor))

    def add_odometry(self, key_from: int, key_to: int, T_from_to: np.ndarray, *,
                     rotation_sigma_rad: float, translation_sigma_m: float) -> None:
        self._factors.add(gtsam.BetweenFactorPose3(key_from, key_to, _pose(T_from_to),
                                                   _noise(rotation_sigma_rad, translation_sigma_m)))

    def add_fix(self, key: int, T_world_sensor: np.ndarray, *, rotation_sigma_rad: float,
                translation_sigma_m: float, huber_k: float | None) -> None:
        noise = _noise(rotation_sigma_rad, translation_sigma_m)
        if huber_k is not None:
            noise = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(huber_k), noise)
        self._factors.add(gtsam.PriorFactorPose3(key, _pose(T_world_sensor), noise))

    def update(self) -> None:
        new_keys = [int(k) for k in self._values.keys()]
        self._isam.update(self._factors, self._values)
        self._keys.extend(sorted(new_keys))
        self._factors = gtsam.NonlinearFactorGraph()
        self._values = gtsam.Values()

    def estimate(self, key: int) -> np.ndarray:
        return np.array(self._isam.calculateEstimatePose3(key).matrix(), dtype=np.float64)

    def all_estimates(self) -> dict[int, np.ndarray]:
        values = self._isam.calculateEstimate()
        return {k: np.array(values.atPose3(k).matrix()) for k in self._keys}

    def position_std_m(self, key: int) -> float:
        """Square root of the largest eigenvalue of the marginal translation covariance (m)."""
        covariance = np.asarray(self._isam.marginalCovariance(key))[3:, 3:]
        return float(np.sqrt(max(np.linalg.eigvalsh(covariance).max(), 0.0)))
