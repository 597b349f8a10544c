"""The locbench adapter: registration, configs, fit / localize / save / load."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from locbench.errors import ConfigError, InvalidInputError
from locbench.plugins import load_plugins
from locbench.protocols import FitContext
from locbench.types import PointCloud, Pose, Sequence
from locbench_pointloc.configs import METHODS
from pointloc.config import paper_config, tiny_config
from .synthetic import random_poses, scans_from_poses

ROOT = Path(__file__).resolve().parents[2]
TINY = {k: v for k, v in tiny_config().model_dump(mode="json").items()}


@pytest.fixture(scope="module")
def registry():
    return load_plugins(autoload=False).registry


def test_every_method_of_the_family_is_registered(registry):
    for name in ["pointloc", "pointloc-no-attention", "pointloc-4096", "pointloc-two-fc",
                 "pointloc-paper", "dcp-pointnet", "dcp-dgcnn"]:
        spec = registry.localizer(name)
        assert spec.plugin == "pointloc" and spec.sequential is False
    assert registry.localizer("pointloc-no-attention").make_config().attention is False
    assert registry.localizer("pointloc-two-fc").make_config().regressor == "two-fc"
    assert registry.localizer("dcp-dgcnn").make_config().architecture == "dcp-dgcnn"
    with pytest.raises(ConfigError, match="unknown key 'atention'"):
        registry.localizer("pointloc").make_config({"atention": False})


def test_importing_the_plugin_does_not_import_torch():
    code = ("import sys; sys.path.insert(0, 'plugins'); import locbench_pointloc.plugin, "
            "locbench_pointloc.configs; assert 'torch' not in sys.modules, 'torch imported'")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("name", sorted(METHODS))
def test_yaml_configs_mirror_the_model_defaults(name):
    model, _ = METHODS[name]
    on_disk = yaml.safe_load((ROOT / "configs" / "localizers" / f"{name}.yaml").read_text())
    assert on_disk == model().model_dump(mode="json")


def test_paper_yaml_holds_the_paper_numbers():
    on_disk = yaml.safe_load((ROOT / "configs" / "pointloc" / "paper.yaml").read_text())
    assert on_disk == paper_config().model_dump(mode="json")
    assert on_disk["num_points"] == 20480 and on_disk["batch_size"] == 32 and on_disk["epochs"] == 100


def _sequence(name: str, count: int, seed: int) -> Sequence:
    poses = random_poses(count, seed=seed, yaw_limit=1.0)
    scans = scans_from_poses(poses, count=500)
    return Sequence(name, poses, np.arange(count) * 0.1, lambda i: scans[i],
                    metadata={"environment": "indoor"})


def test_fit_localize_save_load_give_the_same_answers(registry, tmp_path):
    spec = registry.localizer("pointloc")
    localizer = registry.create(spec, dict(TINY, epochs=2))
    assert localizer.trains and not localizer.sequential
    train_seq, val_seq, query = _sequence("map", 10, 1), _sequence("val", 4, 2), _sequence("q", 3, 3)
    localizer.fit([train_seq], FitContext(work_dir=tmp_path / "work", seed=1, validation=[val_seq],
                                          device="cpu", progress=False))
    answers = [localizer.localize(frame.cloud) for frame in query]
    assert all(isinstance(a, Pose) and a.problem() is None for a in answers)
    again = localizer.localize(query[0].cloud)
    np.testing.assert_array_equal(again.matrix, answers[0].matrix)  # deterministic per scan
    saved = tmp_path / "saved"
    saved.mkdir()
    localizer.save(saved)
    assert localizer.storage_bytes() == (saved / "model.pt").stat().st_size > 10_000
    fresh = registry.create(spec, dict(TINY, epochs=2))
    fresh.load(saved)
    for frame, answer in zip(query, answers):
        np.testing.assert_allclose(fresh.localize(frame.cloud).matrix, answer.matrix, atol=1e-6)
    with pytest.raises(InvalidInputError):
        fresh.localize(PointCloud(np.zeros((0, 3), np.float32)))
