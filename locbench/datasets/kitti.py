"""KITTI odometry loader (`kitti:PATH`).

Layout: ROOT/sequences/XX/velodyne/NNNNNN.bin (float32 rows x, y, z, reflectance),
ROOT/sequences/XX/calib.txt (`Tr:` = T_cam0_velo, 3x4), ROOT/sequences/XX/times.txt (s) and
ROOT/poses/XX.txt (T_world_cam0, 3x4 rows; sequences 00-10 only). LiDAR ground truth is
T_world_velo = Tr^-1 . T_world_cam0 . Tr (a world frame aligned with the first velodyne frame).
Default splits: map = the first sequence, query = the others (a single sequence is both).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence as Seq

import numpy as np

from locbench.datasets.common import (_content_lines, _numbers, check_pose_matrix, inside_root, read_bin_rows,
                                      read_times, resolve_root)
from locbench.posefiles import read_pose_file
from locbench.environments import retrieval_radii
from locbench.errors import DatasetError
from locbench.types import Dataset, Sequence, Splits


def read_calib_tr(path: Path) -> np.ndarray:
    """The 4x4 velodyne-to-cam0 transform (`Tr:` line) of a KITTI calib.txt."""
    for number, text in _content_lines(path):
        key, _, rest = text.partition(":")
        if key.strip() in ("Tr", "Tr_velo_to_cam"):
            values = _numbers(rest, path, number)
            if len(values) != 12:
                raise DatasetError(f"Tr needs 12 numbers, got {len(values)}", path=path, line=number)
            m = np.eye(4)
            m[:3, :4] = np.reshape(values, (3, 4))
            return check_pose_matrix(m, path, line=number)
    raise DatasetError("no 'Tr:' line (velodyne-to-cam0 transform)", path=path)


def cam0_to_velodyne_poses(poses_cam0: np.ndarray, tr: np.ndarray) -> np.ndarray:
    """T_w_velo = Tr^-1 . T_w_cam0 . Tr for (M, 4, 4) cam0 poses and Tr = T_cam0_velo."""
    return np.linalg.inv(tr)[None] @ poses_cam0 @ tr[None]


def load_kitti_sequence(root: Path, name: str) -> Sequence:
    folder = root / "sequences" / name
    velodyne = folder / "velodyne"
    if not velodyne.is_dir():
        raise DatasetError("missing velodyne/ folder", path=folder)
    files = sorted(p for p in velodyne.iterdir() if p.suffix == ".bin")
    if not files:
        raise DatasetError("no .bin scans", path=velodyne)
    for p in files:
        inside_root(root, p)
    times_path = folder / "times.txt"
    times = read_times(inside_root(root, times_path)) if times_path.exists() else np.arange(len(files)) * 0.1
    if len(times) != len(files):
        raise DatasetError(f"{len(times)} timestamps for {len(files)} scans", path=times_path,
                           line=min(len(times), len(files)) + 1)
    poses = None
    pose_path = root / "poses" / f"{name}.txt"
    if pose_path.exists():
        cam0, _, fmt = read_pose_file(inside_root(root, pose_path))
        if fmt != "kitti":
            raise DatasetError("expected KITTI 3x4 rows (12 numbers per line)", path=pose_path)
        if len(cam0) != len(files):
            raise DatasetError(f"{len(cam0)} poses for {len(files)} scans of sequence {name}",
                               path=pose_path, line=min(len(cam0), len(files)) + 1)
        tr = read_calib_tr(inside_root(root, folder / "calib.txt"))
        poses = cam0_to_velodyne_poses(cam0, tr)
    sources = [str(p) for p in files]
    return Sequence(name, poses, times, lambda j: read_bin_rows(files[j], 4, frame=j),
                    {"environment": "outdoor"}, sources)


def load_kitti(path: str | os.PathLike, *, sequences: Seq[str] | None = None) -> Dataset:
    """Open a KITTI odometry folder; `sequences` limits which XX folders are read."""
    root = resolve_root(path, "kitti")
    seq_root = root / "sequences"
    if not seq_root.is_dir():
        raise DatasetError("missing sequences/ folder (expected sequences/XX/velodyne/*.bin)", path=root)
    available = sorted(p.name for p in seq_root.iterdir() if p.is_dir())
    names = list(sequences) if sequences is not None else available
    unknown = [n for n in names if n not in available]
    if unknown:
        raise DatasetError(f"unknown sequences {unknown}; available: {', '.join(available)}", path=seq_root)
    seqs = {n: load_kitti_sequence(root, n) for n in names}
    if not seqs:
        raise DatasetError("no sequences", path=seq_root)
    splits = Splits((names[0],), (), tuple(names[1:]) or (names[0],))
    meta = {"environment": "outdoor", "sensor": "Velodyne HDL-64E", "root": str(root),
            "ground_truth": "poses/XX.txt (cam0) converted with calib Tr", **retrieval_radii("outdoor")}
    return Dataset("kitti", seqs, splits, meta)
