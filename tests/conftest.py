"""Fixtures shared by several test folders."""

import pytest

from locbench.testing import tiny_dataset
from tests.datasets.dataset_writers import kitti_lines


@pytest.fixture
def folder_dataset(tmp_path, monkeypatch):
    """The tiny dataset written in the plain-folder layout (map/, query/ with .bin scans and
    poses.txt), with the caches in tmp_path and only the built-in plugins loaded."""
    monkeypatch.setenv("LOCBENCH_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("LOCBENCH_DISABLE_PLUGIN_AUTOLOAD", "1")
    root = tmp_path / "data"
    tiny = tiny_dataset(0)
    for name, seq in (("map", tiny.split("map")[0]), ("query", tiny.split("query")[0])):
        (root / name).mkdir(parents=True)
        for i in range(len(seq)):
            seq[i].points.astype("<f4").tofile(root / name / f"{i:06d}.bin")
        (root / name / "poses.txt").write_text(kitti_lines(seq.frame_poses))
    return root
