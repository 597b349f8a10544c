"""Training: overfitting a handful of scans, checkpoints, resume, model selection, CSV."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch

from pointloc.checkpoint import load_checkpoint, save_checkpoint
from pointloc.config import tiny_config
from pointloc.data import ScanSet, pose_errors
from pointloc.errors import CheckpointError
from pointloc.inference import PointLocPredictor
from pointloc.train import _epoch_batch, _pools, mean_pose_errors, train
from .synthetic import random_poses, scans_from_poses


@pytest.mark.slow
def test_overfits_a_handful_of_scans_to_near_zero_error(tmp_path):
    """8 scans, fixed point subsets: the trained net must reproduce their poses (the loss, the
    standardisation and the log-quaternion inverse map are consistent)."""
    poses = random_poses(8, seed=1, yaw_limit=3.0)
    poses[:, :3, 3] = poses[:, :3, 3] * 10.0 + [100.0, -50.0, 3.0]  # standardisation matters
    scans = ScanSet(scans_from_poses(poses, count=1000), poses)
    config = tiny_config(epochs=300, batch_size=8, resample_each_epoch=False, learning_rate=3e-3,
                         lr_schedule="cosine", checkpoint_every=1000)
    result = train(config, scans, None, tmp_path)
    xyz = _epoch_batch(_pools(scans, config), np.arange(8), config, 0)  # the inputs it trained on
    t_err, r_err = pose_errors(PointLocPredictor.from_checkpoint(result.model_path).predict_xyz(xyz), poses)
    baseline_t, baseline_r = mean_pose_errors(poses, poses)
    assert baseline_t > 5.0 and baseline_r > 30.0
    assert t_err.max() < 0.25 and np.median(t_err) < 0.1, t_err
    assert r_err.max() < 4.0 and np.median(r_err) < 2.0, r_err


@pytest.mark.slow
def test_beats_mean_pose_on_scans_it_never_saw(tmp_path):
    """What pointloc is for: trained on 96 scans of the room, on 16 new poses it must be far better
    than always answering the training mean pose (measured 0.27 m / 7.4 deg against 0.89 m / 15 deg)."""
    poses, query_poses = random_poses(96, seed=1, yaw_limit=0.6), random_poses(16, seed=2, yaw_limit=0.6)
    config = tiny_config(epochs=30, batch_size=8, learning_rate=3e-3, lr_schedule="cosine", checkpoint_every=1000)
    result = train(config, ScanSet(scans_from_poses(poses, count=600), poses), None, tmp_path)
    estimates = PointLocPredictor.from_checkpoint(result.model_path).predict_many(
        scans_from_poses(query_poses, count=600))
    t_err, r_err = pose_errors(estimates, query_poses)
    baseline_t, baseline_r = mean_pose_errors(poses, query_poses)
    assert baseline_t > 0.5 and baseline_r > 10.0
    assert t_err.mean() < 0.5 * baseline_t, (t_err.mean(), baseline_t)
    assert r_err.mean() < 0.7 * baseline_r, (r_err.mean(), baseline_r)


def test_checkpoint_round_trip_and_incomplete_files(tmp_path):
    payload = {"weights": torch.arange(6.0).reshape(2, 3), "epoch": 3, "config": {"a": [1, 2]}}
    path = save_checkpoint(tmp_path / "x.pt", payload)
    data = load_checkpoint(path)
    assert torch.equal(data["weights"], payload["weights"]) and data["epoch"] == 3
    assert data["versions"]["torch"] == str(torch.__version__)
    assert [p.name for p in tmp_path.iterdir()] == ["x.pt"]  # no temp file left behind
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(path.read_bytes()[:100])
    with pytest.raises(CheckpointError):
        load_checkpoint(truncated)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(1)}, foreign)  # loadable, but not marked complete
    with pytest.raises(CheckpointError, match="complete"):
        load_checkpoint(foreign)
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")


def _tiny_sets():
    train_poses, val_poses = random_poses(12, seed=2, yaw_limit=1.0), random_poses(4, seed=3, yaw_limit=1.0)
    return (ScanSet(scans_from_poses(train_poses, count=400), train_poses),
            ScanSet(scans_from_poses(val_poses, count=400), val_poses))


def test_resume_continues_exactly_where_training_stopped(tmp_path):
    train_set, val_set = _tiny_sets()
    straight = train(tiny_config(epochs=3), train_set, val_set, tmp_path / "a")
    train(tiny_config(epochs=2), train_set, val_set, tmp_path / "b")
    resumed = train(tiny_config(epochs=3), train_set, val_set, tmp_path / "b")
    a = load_checkpoint(tmp_path / "a" / "last.pt")["train_state"]
    b = load_checkpoint(tmp_path / "b" / "last.pt")["train_state"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    rows = list(csv.DictReader((tmp_path / "b" / "metrics.csv").open()))
    assert [int(r["epoch"]) for r in rows] == [0, 1, 2]
    assert resumed.best_epoch == straight.best_epoch


def test_model_selection_uses_the_validation_split(tmp_path):
    train_set, val_set = _tiny_sets()
    result = train(tiny_config(epochs=4), train_set, val_set, tmp_path)
    rows = list(csv.DictReader((tmp_path / "metrics.csv").open()))
    scores = [float(r["val_score"]) for r in rows]
    assert result.best_epoch == int(np.argmin(scores))
    model = load_checkpoint(result.model_path)
    assert model["epoch"] == result.best_epoch
    assert set(model) >= {"config", "state_dict", "normalizer", "versions"}
    assert all(float(r["val_t_mean_m"]) > 0 for r in rows)


def test_same_seed_same_weights_different_seed_different_weights(tmp_path):
    train_set, _ = _tiny_sets()
    runs = [train(tiny_config(epochs=1, seed=s), train_set, None, tmp_path / f"{i}")
            for i, s in enumerate([5, 5, 6])]
    w = [load_checkpoint(r.model_path)["state_dict"] for r in runs]
    key = next(k for k in w[0] if k.endswith("weight"))
    assert torch.equal(w[0][key], w[1][key]) and not torch.equal(w[0][key], w[2][key])


def test_auto_radii_fill_the_balls_scale_with_the_scene_and_are_stored(tmp_path):
    """'auto' radii: a typical ball holds its K distinct points at every layer (fixed radii can
    leave the upper layers pooling their own centre only), and scaling the scans by 5 scales them."""
    from pointloc.model import build_model  # noqa: PLC0415

    train_set, _ = _tiny_sets()
    big = ScanSet([p * 5.0 for p in train_set.points], train_set.poses)
    radii = []
    for name, scans in [("small", train_set), ("big", big)]:
        result = train(tiny_config(epochs=1, sa_radii="auto"), scans, None, tmp_path / name)
        radii.append(load_checkpoint(result.model_path)["config"]["sa_radii"])
    assert all(isinstance(r, float) for r in radii[0])
    np.testing.assert_allclose(np.array(radii[1]) / np.array(radii[0]), 5.0, rtol=0.02)
    config = tiny_config(sa_radii=radii[0])
    net = build_model(config)
    xyz = torch.from_numpy(_epoch_batch(_pools(train_set, config), np.arange(4), config, 0))
    for (_, group), spec in zip(net.geometry(xyz), net.layer_specs):
        distinct = np.mean([len(np.unique(row)) for row in group.reshape(-1, spec.samples).numpy()])
        assert distinct >= spec.samples / 3, (spec, distinct)


def test_time_cap_stops_early_and_still_leaves_a_model(tmp_path):
    train_set, val_set = _tiny_sets()
    result = train(tiny_config(epochs=50, max_train_seconds=1e-3), train_set, val_set, tmp_path)
    rows = list(csv.DictReader((tmp_path / "metrics.csv").open()))
    assert len(rows) == 1 and result.best_epoch == 0
    assert load_checkpoint(result.model_path)["epoch"] == 0


def test_yaw_augmentation_keeps_world_points_where_they_were():
    poses = random_poses(3, seed=9)
    scans = scans_from_poses(poses, count=300)
    config = tiny_config(yaw_augmentation_deg=180.0, pool_factor=1.0, num_points=300)
    pools = _pools(ScanSet(scans, poses), config)
    plain, _ = _epoch_batch(pools, np.arange(3), tiny_config(pool_factor=1.0, num_points=300), 0, poses)
    turned, new_poses = _epoch_batch(pools, np.arange(3), config, 0, poses)
    assert not np.allclose(turned, plain, atol=1e-3)
    for xyz0, xyz1, p0, p1 in zip(plain, turned, poses, new_poses):
        world0 = xyz0 @ p0[:3, :3].T + p0[:3, 3]
        world1 = xyz1 @ p1[:3, :3].T + p1[:3, 3]
        np.testing.assert_allclose(world1, world0, atol=1e-4)
        np.testing.assert_allclose(p1[:3, 3], p0[:3, 3])
