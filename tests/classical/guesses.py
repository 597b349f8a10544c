"""Test guess providers: ground-truth poses perturbed deterministically (tests only)."""

from __future__ import annotations

import numpy as np

from locbench.protocols import Candidate
from locbench.types import Pose, Sequence


def perturb(pose: np.ndarray, translation_m: float, yaw_deg: float, rng: np.random.Generator) -> np.ndarray:
    """pose @ (random planar offset up to translation_m, yaw up to yaw_deg)."""
    a = np.deg2rad(rng.uniform(-yaw_deg, yaw_deg))
    delta = np.eye(4)
    delta[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    delta[:2, 3] = rng.uniform(-translation_m, translation_m, 2)
    return pose @ delta


class NoisyOracle:
    """Proposes, best first, `decoys` far-off poses then one pose near the truth.

    Looks the truth up by timestamp, so ranking by ICP fitness (not by order) must pick the good one."""

    def __init__(self, sequences: list[Sequence], near_m: float = 1.5, near_yaw_deg: float = 5.0,
                 decoys: int = 1, seed: int = 0):
        self.truth = {round(float(t), 6): p for s in sequences
                      for t, p in zip(s.frame_timestamps, s.frame_poses)}
        self.near_m, self.near_yaw_deg, self.decoys, self.seed = near_m, near_yaw_deg, decoys, seed
        self.calls = 0

    def candidates(self, cloud, k):
        self.calls += 1
        truth = self.truth[round(float(cloud.timestamp), 6)]
        rng = np.random.default_rng([self.seed, int(round(cloud.timestamp * 1000))])
        out = [Candidate(Pose(perturb(truth, 25.0, 90.0, rng)), 0.1, 0) for _ in range(self.decoys)]
        out.append(Candidate(Pose(perturb(truth, self.near_m, self.near_yaw_deg, rng)), 0.2, 1))
        return out[:k]


class OracleFixes:
    """A stand-in global localizer for `kiss` tests: truth + Gaussian noise, every `outlier_every`-th
    call a pose `outlier_m` off (what a wrong place-recognition match does). Not a Localizer
    subclass on purpose: it only needs fit / reset / localize / frame_diagnostics / storage."""

    sequential = False

    def __init__(self, sequences: list[Sequence], noise_m: float = 0.1, noise_deg: float = 0.3,
                 outlier_every: int | None = None, outlier_m: float = 8.0, seed: int = 0):
        self.truth = {round(float(t), 6): p for s in sequences
                      for t, p in zip(s.frame_timestamps, s.frame_poses)}
        self.noise_m, self.noise_deg = noise_m, noise_deg
        self.outlier_every, self.outlier_m = outlier_every, outlier_m
        self.rng = np.random.default_rng(seed)
        self.calls = 0

    def fit(self, map_sequences, context):
        pass

    def reset(self, sequence):
        pass

    def storage_bytes(self):
        return 0

    def save(self, directory):
        pass

    def load(self, directory):
        pass

    def frame_diagnostics(self):
        return {"converged": True, "fitness": 0.95}

    def localize(self, cloud):
        self.calls += 1
        truth = self.truth[round(float(cloud.timestamp), 6)]
        a = np.deg2rad(self.rng.normal(0, self.noise_deg))
        delta = np.eye(4)
        delta[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
        delta[:3, 3] = self.rng.normal(0, self.noise_m, 3)
        if self.outlier_every and self.calls % self.outlier_every == 0:
            delta[:2, 3] += [self.outlier_m, -self.outlier_m / 2]
        return Pose(truth @ delta)
