"""Paths from a dataset never escape its root: sequence names, split names and manifest entries
with `..`, and symlinks (files or folders) that point outside the root, are refused by every
loader; symlinks that stay inside the root are still accepted."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from locbench.datasets.folder import load_folder
from locbench.datasets.kitti import load_kitti
from locbench.datasets.nclt import load_nclt
from locbench.datasets.oxford import load_oxford
from locbench.datasets.splits import apply_split_overrides
from locbench.datasets.vreloc import load_vreloc
from locbench.errors import DatasetError

from tests.datasets.dataset_writers import kitti_lines, pose, random_scan, write_folder_sequence

OUTSIDE = "outside the dataset root"


def move_out(path: Path, outside: Path) -> None:
    """Replace `path` by a symlink to a copy of it outside the root."""
    outside.mkdir(parents=True, exist_ok=True)
    target = outside / path.name
    path.rename(target)
    os.symlink(target, path)


# ------------------------------------------------------------------------------------------ folder

def _folder(tmp_path) -> Path:
    rng = np.random.default_rng(0)
    root = tmp_path / "root"
    for name in ("a", "b"):
        write_folder_sequence(root / name, [random_scan(rng, 50) for _ in range(2)], [pose(), pose(1.0)],
                              times=[0.0, 0.1])
    return root


@pytest.mark.parametrize("victim", ["b/poses.txt", "b/times.txt", "b/000001.bin"])
def test_folder_file_symlinked_outside_is_refused(tmp_path, victim):
    root = _folder(tmp_path)
    load_folder(root)
    move_out(root / victim, tmp_path / "elsewhere")
    with pytest.raises(DatasetError, match=OUTSIDE):
        load_folder(root)


def test_folder_sequence_folder_symlinked_outside_is_refused(tmp_path):
    root = _folder(tmp_path)
    move_out(root / "b", tmp_path / "elsewhere")
    with pytest.raises(DatasetError, match=OUTSIDE):
        load_folder(root)


def test_folder_scans_subfolder_symlinked_outside_is_refused(tmp_path):
    root = _folder(tmp_path)
    rng = np.random.default_rng(1)
    write_folder_sequence(tmp_path / "elsewhere" / "scans", [random_scan(rng, 50) for _ in range(2)])
    os.symlink(tmp_path / "elsewhere" / "scans", root / "a" / "scans")
    with pytest.raises(DatasetError, match=OUTSIDE):
        load_folder(root)


def test_folder_manifest_symlinked_outside_is_refused(tmp_path):
    root = _folder(tmp_path)
    (tmp_path / "dataset.json").write_text(json.dumps({"name": "x"}))
    os.symlink(tmp_path / "dataset.json", root / "dataset.json")
    with pytest.raises(DatasetError, match=OUTSIDE):
        load_folder(root)


@pytest.mark.parametrize("name", ["../../etc", "..", "../root/a", "/etc", "a/../../b"])
def test_folder_manifest_naming_paths_outside_is_refused(tmp_path, name):
    root = _folder(tmp_path)
    (root / "dataset.json").write_text(json.dumps({"splits": {"map": [name], "query": ["a"]},
                                                   "sequences": {name: {"metadata": {"x": 1}}}}))
    with pytest.raises(DatasetError, match=r"unknown sequence '.*'; sequences: a, b"):
        load_folder(root)


def test_folder_manifest_cannot_move_the_root(tmp_path):
    root = _folder(tmp_path)
    (root / "dataset.json").write_text(json.dumps({"metadata": {"root": "/etc"}}))
    assert load_folder(root).metadata["root"] == str(root.resolve())


@pytest.mark.parametrize("name", ["../../etc", "../root/a", "a/.."])
def test_split_overrides_naming_paths_outside_are_refused(tmp_path, name):
    ds = load_folder(_folder(tmp_path))
    with pytest.raises(DatasetError, match="unknown"):
        apply_split_overrides(ds, map=[name], query=["a"])


def test_folder_symlinks_inside_the_root_are_accepted(tmp_path):
    root = _folder(tmp_path)
    (root / "store").mkdir()
    target = root / "store" / "scan.bin"
    (root / "b" / "000001.bin").rename(target)
    os.symlink(target, root / "b" / "000001.bin")
    seq = load_folder(root, name="x").sequences["b"]
    assert seq[1].points.shape == (50, 4)


# ------------------------------------------------------------------------------------------- KITTI

def _kitti(tmp_path) -> Path:
    root = tmp_path / "kitti"
    rng = np.random.default_rng(0)
    folder = root / "sequences" / "00"
    (folder / "velodyne").mkdir(parents=True)
    for i in range(2):
        random_scan(rng, 50).astype("<f4").tofile(folder / "velodyne" / f"{i:06d}.bin")
    (folder / "times.txt").write_text("0.0\n0.1\n")
    (folder / "calib.txt").write_text("Tr: " + " ".join(map(str, np.eye(4)[:3].ravel())) + "\n")
    (root / "poses").mkdir()
    (root / "poses" / "00.txt").write_text(kitti_lines([pose(), pose(1.0)]))
    return root


@pytest.mark.parametrize("victim", ["poses/00.txt", "sequences/00/calib.txt", "sequences/00/times.txt",
                                    "sequences/00/velodyne/000001.bin", "sequences/00/velodyne",
                                    "sequences/00"])
def test_kitti_symlinks_outside_are_refused(tmp_path, victim):
    root = _kitti(tmp_path)
    load_kitti(root)
    move_out(root / victim, tmp_path / "elsewhere")
    with pytest.raises(DatasetError, match=OUTSIDE):
        load_kitti(root)


@pytest.mark.parametrize("name", ["../../etc", "../sequences/00", "..", "00/../.."])
def test_kitti_sequence_names_with_dotdot_are_refused(tmp_path, name):
    with pytest.raises(DatasetError, match="unknown sequences"):
        load_kitti(_kitti(tmp_path), sequences=[name])


# ------------------------------------------------------------------------------------------ vReLoc

def _vreloc(tmp_path) -> Path:
    root = tmp_path / "vreloc"
    rng = np.random.default_rng(0)
    (root / "seq-03").mkdir(parents=True)
    for i in range(2):
        np.ascontiguousarray(random_scan(rng, 50).T).astype("<f4").tofile(root / "seq-03" / f"frame-{i:06d}.bin")
        (root / "seq-03" / f"frame-{i:06d}.pose.txt").write_text(
            "\n".join(" ".join(map(repr, row)) for row in pose(0.1 * i).tolist()) + "\n")
    return root


@pytest.mark.parametrize("victim", ["seq-03/frame-000001.bin", "seq-03/frame-000001.pose.txt", "seq-03"])
def test_vreloc_symlinks_outside_are_refused(tmp_path, victim):
    root = _vreloc(tmp_path)
    load_vreloc(root)
    move_out(root / victim, tmp_path / "elsewhere")
    with pytest.raises(DatasetError, match=OUTSIDE):
        load_vreloc(root)


# ----------------------------------------------------------------------------------- Oxford, NCLT

RUN = "2019-01-11-14-02-26"


def _oxford(tmp_path) -> Path:
    root = tmp_path / "oxford"
    rng = np.random.default_rng(0)
    scans = root / RUN / "velodyne_left"
    scans.mkdir(parents=True)
    for stamp in (1_000_000, 1_100_000):
        np.ascontiguousarray(random_scan(rng, 50).T).astype("<f4").tofile(scans / f"{stamp}.bin")
    (root / RUN / "gps").mkdir()
    (root / RUN / "gps" / "ins.csv").write_text(
        "timestamp,northing,easting,down,roll,pitch,yaw\n900000,0,0,0,0,0,0\n1200000,3,0,0,0,0,0.3\n")
    (root / "extrinsics").mkdir()
    (root / "extrinsics" / "ins.txt").write_text("0 0 0 0 0 0\n")
    return root


@pytest.mark.parametrize("victim", [f"{RUN}/gps/ins.csv", f"{RUN}/velodyne_left/1100000.bin",
                                    f"{RUN}/velodyne_left", "extrinsics/ins.txt"])
def test_oxford_symlinks_outside_are_refused(tmp_path, victim):
    root = _oxford(tmp_path)
    load_oxford(root)
    move_out(root / victim, tmp_path / "elsewhere")
    with pytest.raises(DatasetError, match=OUTSIDE):
        load_oxford(root)


def _nclt(tmp_path) -> Path:
    root = tmp_path / "nclt"
    scans = root / "2012-01-22" / "velodyne_sync"
    scans.mkdir(parents=True)
    record = np.dtype([("x", "<u2"), ("y", "<u2"), ("z", "<u2"), ("i", "u1"), ("l", "u1")])
    for u in (1_000_000, 1_100_000):
        np.full(3, 20000, dtype=record).tofile(scans / f"{u}.bin")
    (root / "groundtruth_2012-01-22.csv").write_text("900000,0,0,0,0,0,0\n1200000,3,0,0,0,0,0.3\n")
    return root


@pytest.mark.parametrize("victim", ["groundtruth_2012-01-22.csv", "2012-01-22/velodyne_sync/1100000.bin",
                                    "2012-01-22/velodyne_sync"])
def test_nclt_symlinks_outside_are_refused(tmp_path, victim):
    root = _nclt(tmp_path)
    load_nclt(root)
    move_out(root / victim, tmp_path / "elsewhere")
    with pytest.raises(DatasetError, match=OUTSIDE):
        load_nclt(root)
