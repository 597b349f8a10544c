"""DistributedDataParallel: two CPU processes under torchrun (gloo) end with identical weights."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import torch
import yaml

from pointloc.config import tiny_config
from pointloc.data import ScanSet
from .synthetic import random_poses, scans_from_poses


@pytest.mark.slow
def test_two_process_training_keeps_replicas_identical(tmp_path):
    poses = random_poses(16, seed=8, yaw_limit=1.0)
    ScanSet(scans_from_poses(poses, count=300), poses).save_npz(tmp_path / "train.npz")
    # 16 scans over 2 ranks, batch 4: two optimizer steps per rank.
    config = tiny_config(epochs=1, batch_size=4, threads=1).model_dump(mode="json")
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(config))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "pointloc.train", "--train", str(tmp_path / "train.npz"), "--out",
           str(tmp_path / "run"), "--config", str(tmp_path / "config.yaml"),
           "--rank-weights-dir", str(tmp_path / "ranks")]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    w0 = torch.load(tmp_path / "ranks" / "rank0.pt", weights_only=True)
    w1 = torch.load(tmp_path / "ranks" / "rank1.pt", weights_only=True)
    assert w0.keys() == w1.keys()
    assert all(torch.equal(w0[k], w1[k]) for k in w0), [k for k in w0 if not torch.equal(w0[k], w1[k])]
    # The step really happened: weights moved away from the seeded initialisation.
    from pointloc.model import build_model
    torch.manual_seed(config["seed"])
    init = build_model(tiny_config()).state_dict()
    moved = [k for k in init if k.endswith("weight") and not torch.equal(init[k], w0["net." + k])]
    assert moved
    assert (tmp_path / "run" / "model.pt").exists()
