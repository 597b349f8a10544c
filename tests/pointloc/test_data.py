"""Pose targets and inverse maps, sampling determinism, the loss."""

from __future__ import annotations

import numpy as np
import torch

from locbench.geometry import quaternion_log, rotation_to_quaternion
from pointloc.data import (PoseNormalizer, headings, inference_sample,
                           log_quaternions_to_quaternions, pose_errors, reference_heading,
                           rotations_to_log_quaternions, sample_points)
from pointloc.losses import PoseLoss
from .synthetic import random_poses


def test_log_quaternion_targets_match_locbench_and_invert():
    poses = random_poses(50, seed=4)
    log_q = rotations_to_log_quaternions(poses[:, :3, :3])
    for pose, u in zip(poses, log_q):
        np.testing.assert_allclose(u, quaternion_log(rotation_to_quaternion(pose[:3, :3])), atol=1e-9)
    q = log_quaternions_to_quaternions(log_q)
    assert np.all(q[:, 0] >= 0)
    assert np.linalg.norm(log_q, axis=1).max() <= np.pi / 2 + 1e-9  # w >= 0 hemisphere


def test_normalizer_round_trip_and_standardisation():
    poses = random_poses(40, seed=5)
    poses[:, :3, 3] *= 100.0  # outdoor-sized translations
    norm = PoseNormalizer.fit(poses)
    t, q = norm.encode(poses)
    np.testing.assert_allclose(t.mean(0), 0, atol=1e-5)
    np.testing.assert_allclose(t.std(0)[:2], 1, atol=1e-4)
    # z varies by centimetres: its std is floored at 10 % of the widest axis's, not blown up to 1.
    raw_std = poses[:, :3, 3].std(0)
    assert raw_std[2] < 0.1 * raw_std.max()
    np.testing.assert_allclose(norm.t_std[2], 0.1 * raw_std.max())
    assert t.std(0)[2] < 1.0
    back = norm.decode(t, q)
    t_err, r_err = pose_errors(back, poses)
    assert t_err.max() < 1e-3 and r_err.max() < 1e-3
    again = PoseNormalizer.from_dict(norm.to_dict())
    np.testing.assert_array_equal(again.t_mean, norm.t_mean)
    assert again.yaw_ref == norm.yaw_ref
    identity = PoseNormalizer.fit(poses, standardize=False)
    np.testing.assert_allclose(identity.encode(poses)[0], poses[:, :3, 3], rtol=1e-6)


def _yaw_poses(yaw_deg: np.ndarray) -> np.ndarray:
    poses = np.tile(np.eye(4), (len(yaw_deg), 1, 1))
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    poses[:, 0, 0], poses[:, 0, 1], poses[:, 1, 0], poses[:, 1, 1] = c, -s, s, c
    return poses


def test_reference_heading_moves_the_log_q_jump_off_a_street_grid():
    """Headings of a street grid (0/90/180/270 deg +- 3): with yaw_ref 0 a quarter of them sit on
    the log-q jump at +-180 deg; with the fitted yaw_ref none is within 30 deg of it, and the
    round trip still returns the poses."""
    rng = np.random.default_rng(0)
    yaw = rng.choice([0.0, 90.0, 180.0, -90.0], 400) + rng.uniform(-3, 3, 400)
    poses = _yaw_poses(yaw)
    wrapped = np.angle(np.exp(1j * np.radians(yaw)), deg=True)
    np.testing.assert_allclose(np.degrees(headings(poses[:, :3, :3])), wrapped, atol=1e-9)
    norm = PoseNormalizer.fit(poses)
    relative = np.degrees(2 * np.abs(norm.encode(poses)[1][:, 2]))  # |relative yaw|
    assert relative.max() < 150.0
    naive = np.degrees(2 * np.abs(PoseNormalizer(norm.t_mean, norm.t_std).encode(poses)[1][:, 2]))
    assert (naive > 170.0).sum() > 50
    t_err, r_err = pose_errors(norm.decode(*norm.encode(poses)), poses)
    assert r_err.max() < 1e-3
    # One heading: the jump goes opposite it, i.e. yaw_ref is that heading.
    assert abs(np.degrees(reference_heading(_yaw_poses(np.array([10.0]))[:, :3, :3])) - 10.0) <= 1.0


def test_inference_sampling_is_deterministic_per_scan():
    rng = np.random.default_rng(0)
    scan = rng.normal(size=(5000, 4)).astype(np.float32)
    a, b = inference_sample(scan, 512), inference_sample(scan.copy(), 512)
    assert a.shape == (512, 3) and np.array_equal(a, b)
    other = scan.copy()
    other[0, 0] += 1.0
    assert not np.array_equal(inference_sample(other, 512), a)
    small = sample_points(scan[:100], 512, rng)  # fewer points than asked: all kept + repeats
    assert small.shape == (512, 3) and len(np.unique(small, axis=0)) == 100


def test_loss_matches_the_paper_formula():
    loss_fn = PoseLoss(beta0=0.5, gamma0=-3.0)
    t_pred, t_true = torch.tensor([[1.0, 2.0, 3.0]]), torch.tensor([[0.0, 0.0, 0.0]])
    q_pred, q_true = torch.tensor([[0.1, 0.0, 0.0]]), torch.tensor([[0.0, 0.2, 0.0]])
    loss, parts = loss_fn(t_pred, q_pred, t_true, q_true)
    expected = 6.0 * np.exp(-0.5) + 0.5 + 0.3 * np.exp(3.0) - 3.0
    assert abs(float(loss.detach()) - expected) < 1e-4
    assert abs(parts["t_l1"] - 6.0) < 1e-6
    assert [p.requires_grad for p in loss_fn.parameters()] == [True, True]
    assert not any(p.requires_grad for p in PoseLoss(learnable=False).parameters())
