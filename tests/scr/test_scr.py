"""The scr plugin: registration, configs, projection, training (overfit, resume, better than
mean-pose). The contract kit runs it from tests/contract; tests/core/test_configs checks its YAML."""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from locbench.errors import ConfigError
from locbench.plugins import load_plugins
from locbench.protocols import FitContext
from locbench.testing import tiny_dataset
from locbench_scr.bev import BevGrid, project
from locbench_scr.config import ScrConfig
from locbench_scr.localizer import collect_scans
from locbench_scr.train import ScrPredictor, ScrTrainingError, grid_of, train
from pointloc.data import pose_errors

ROOT = Path(__file__).resolve().parents[2]
LOG = logging.getLogger("test-scr")
SMALL = {"grid_cells": 32, "cell_m": 1.5, "widths": [8, 16, 32, 32], "head_width": 32,
         "batch_size": 4, "points_per_scan": 512, "ransac_hypotheses": 128,
         "max_train_seconds": None, "threads": 1, "progress": False}


@pytest.fixture(scope="module")
def registry():
    return load_plugins(autoload=False).registry


def test_both_methods_are_registered_and_reject_unknown_keys(registry):
    assert registry.localizer("scr").make_config().reliability is True
    assert registry.localizer("scr-uniform").make_config().reliability is False
    assert registry.localizer("scr").plugin == "scr"
    with pytest.raises(ConfigError, match="unknown key 'grid'"):
        registry.localizer("scr").make_config({"grid": 64})


def test_importing_the_plugin_does_not_import_torch():
    code = ("import sys; sys.path.insert(0, 'plugins'); import locbench_scr.plugin, "
            "locbench_scr.config, locbench_scr.bev, locbench_scr.ransac; "
            "assert 'torch' not in sys.modules, 'torch imported'")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_auto_fields_resolve_from_the_environment():
    indoor = ScrConfig().resolve_environment("indoor")
    outdoor = ScrConfig().resolve_environment("outdoor")
    assert indoor.environment == "indoor" and outdoor.environment == "outdoor"
    assert indoor.cell_m < outdoor.cell_m and indoor.inlier_threshold_m < outdoor.inlier_threshold_m
    assert ScrConfig(cell_m=0.5).resolve_environment("indoor").cell_m == 0.5  # explicit wins
    assert ScrConfig().resolve_environment("unknown").environment == "outdoor"


def test_projection_keeps_points_inside_the_grid_and_their_cell_means():
    grid = BevGrid(cells=16, cell_m=1.0, z_min=-2.0, z_max=2.0, slices=4)
    points = np.array([[0.5, 0.5, 0.0], [1.5, 0.5, 1.0], [-7.9, -7.9, -1.9], [-6.5, -7.5, -1.5],
                       [20.0, 0.0, 0.0], [0.0, 0.0, 3.0]], np.float32)
    proj = project(points, grid)
    assert proj.features.shape == (grid.channels, 16, 16)
    assert proj.features[:4].sum() == pytest.approx(4 * np.log(2.0))  # 4 kept points, 1 per cell
    # output cells are 4 x 4 input cells: (0.5,0.5) and (1.5,0.5) share one, the corner two another
    assert proj.cell_index.tolist() == [0, 2 * 4 + 2]
    np.testing.assert_allclose(proj.cell_points, [[-7.2, -7.7, -1.7], [1.0, 0.5, 0.5]], atol=1e-6)


def _scans(sequences, pool=512):
    return collect_scans(sequences, pool, seed=0)


def test_overfits_a_handful_of_scans_to_near_zero_error(tmp_path):
    """Six scans, no augmentation, 150 epochs: the solved poses of the training scans themselves
    come out at 0.2 m / 0.5 deg on average, 0.5 m / 1 deg at worst (measured: means 0.11-0.13 m,
    0.2-0.3 deg; worst 0.35 m, 0.7 deg), against 1.5 m BEV cells (6 m output cells, ~30
    correspondences per scan) and a mean-pose error of ~8 m / ~90 deg: the network memorised the
    cells' world coordinates."""
    torch.manual_seed(0)
    scans, poses = _scans(tiny_dataset().split("map"))
    pick = np.arange(0, 32, 6)[:6]
    scans, poses = [scans[i] for i in pick], poses[pick]
    config = ScrConfig(**dict(SMALL, epochs=150, learning_rate=3e-3, batch_size=6,
                              yaw_augmentation_deg=0.0, shift_augmentation_m=0.0,
                              keep_points_min=1.0, inlier_threshold_m=1.0, weight_decay=0.0)).resolve_environment("outdoor")
    result = train(config, scans, poses, scans, poses, tmp_path, torch.device("cpu"), LOG)
    predictor = ScrPredictor.from_checkpoint(result.model_path, torch.device("cpu"))
    estimates = np.stack([predictor.predict(s).matrix for s in scans])
    t_err, r_err = pose_errors(estimates, poses)
    assert t_err.mean() < 0.2 and t_err.max() < 0.5, t_err
    assert r_err.mean() < 0.5 and r_err.max() < 1.0, r_err


def test_resumed_training_equals_an_uninterrupted_one(tmp_path):
    dataset = tiny_dataset()
    scans, poses = _scans(dataset.split("map"))
    val, val_poses = _scans(dataset.split("validation"))
    base = ScrConfig(**SMALL, epochs=3).resolve_environment("outdoor")
    whole = train(base, scans, poses, val, val_poses, tmp_path / "whole", torch.device("cpu"), LOG)
    first = base.model_copy(update={"max_train_seconds": 1e-9})  # stops after its first epoch
    train(first, scans, poses, val, val_poses, tmp_path / "split", torch.device("cpu"), LOG)
    with pytest.raises(ScrTrainingError, match="another config"):
        train(base.model_copy(update={"learning_rate": 1e-4}), scans, poses, val, val_poses,
              tmp_path / "split", torch.device("cpu"), LOG)
    assert torch.load(tmp_path / "split" / "last.pt", weights_only=True)["epoch"] == 0
    resumed = train(base, scans, poses, val, val_poses, tmp_path / "split", torch.device("cpu"), LOG)
    assert resumed.epochs_run == whole.epochs_run == 3
    a = torch.load(whole.model_path, weights_only=True)["model"]
    b = torch.load(resumed.model_path, weights_only=True)["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_localizes_better_than_mean_pose_on_the_tiny_world(registry, tmp_path):
    dataset = tiny_dataset()
    query = dataset.split("query")[0]
    mean_pose = registry.create("mean-pose")
    scr = registry.create("scr", dict(SMALL, epochs=40, learning_rate=3e-3))
    for localizer, name in ((mean_pose, "mean"), (scr, "scr")):
        localizer.fit(dataset.split("map"), FitContext(work_dir=tmp_path / name, seed=0,
                      validation=dataset.split("validation"), device="cpu", threads=1, progress=False))
    errors = {}
    for localizer, name in ((mean_pose, "mean"), (scr, "scr")):
        estimates = np.stack([localizer.localize(frame.cloud).matrix for frame in query])
        errors[name] = pose_errors(estimates, query.frame_poses)
    assert 0.0 <= scr.frame_diagnostics()["inlier_ratio"] <= 1.0
    assert errors["scr"][0].mean() < 0.25 * errors["mean"][0].mean(), errors
    assert errors["scr"][1].mean() < 0.25 * errors["mean"][1].mean(), errors


def test_grid_of_a_resolved_config():
    grid = grid_of(ScrConfig().resolve_environment("outdoor"))
    assert grid.half_m == 64.0 and grid.channels == 11 and grid.output_cells == 32
