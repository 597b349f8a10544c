"""Done-when of issue 20: `locbench run --methods icp,scancontext,kiss --dataset rosbag:...` on bags
written from the simulated quick town gives the same errors (within 1 mm) as the same scans read
from the folder layout."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from locbench.cli import main
from locbench.datasets.rosbag_writer import write_rosbag

METHODS = ("icp", "scancontext", "kiss")


def frame_errors(run: Path, method: str, sequence: str) -> dict[int, tuple[str, float]]:
    with open(run / "frames" / method / f"{sequence}.csv") as f:
        return {int(row["frame"]): (row["status"], float(row["translation_error_m"] or "nan"))
                for row in csv.DictReader(f)}


@pytest.mark.slow
def test_bag_run_matches_folder_run(quick_town, tmp_path, monkeypatch):
    monkeypatch.setenv("LOCBENCH_CACHE_DIR", str(tmp_path / "cache"))
    root = Path(quick_town.metadata["root"])
    write_rosbag(tmp_path / "full1.bag", quick_town.sequences["full1"], storage="ros1")  # ROS 1 map bag
    write_rosbag(tmp_path / "full6", quick_town.sequences["full6"], storage="mcap")  # ROS 2 mcap query bag
    common = ["--methods", ",".join(METHODS), "--map", "full1", "--query", "full6", "--threads", "1", "--seed", "0"]
    bag_run, folder_run = tmp_path / "bag-run", tmp_path / "folder-run"
    assert main(["run", "--dataset", f"rosbag:{tmp_path / 'full1.bag'},full6", "--out", str(bag_run), *common]) == 0
    assert main(["run", "--dataset", f"folder:{root}", "--out", str(folder_run), *common]) == 0
    for method in METHODS:
        from_bag, from_folder = frame_errors(bag_run, method, "full6"), frame_errors(folder_run, method, "full6")
        assert from_bag.keys() == from_folder.keys() and len(from_bag) == len(quick_town.sequences["full6"])
        assert [s for s, _ in from_bag.values()] == [s for s, _ in from_folder.values()]
        a = np.array([e for _, e in from_bag.values()])
        b = np.array([e for _, e in from_folder.values()])
        ok = np.isfinite(b)
        assert ok.sum() >= 0.8 * len(b), method
        np.testing.assert_array_equal(np.isfinite(a), ok)
        assert np.abs(a[ok] - b[ok]).max() <= 1e-3, (method, np.abs(a[ok] - b[ok]).max())
