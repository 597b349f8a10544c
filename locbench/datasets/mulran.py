"""MulRan loader (`mulran:PATH`): Ouster OS1-64 scans and global poses, as the dataset publishes them.

Layout: ROOT/<seq>/ (e.g. DCC01, KAIST02, Riverside03, Sejong01) with
- `sensor_data/Ouster/<unix_ns>.bin` (or `Ouster/<unix_ns>.bin`): float32 rows x, y, z, intensity;
- `global_pose.csv`: per line `unix_ns, r11, r12, r13, tx, r21, r22, r23, ty, r31, r32, r33, tz`,
  T_world_base (3x4 row-major) in the dataset's global (UTM-based) frame, no header.
Scan pose = T_world_base(t) (lerp + slerp at the scan time) . T_base_lidar, with T_base_lidar the
MulRan calibration x 1.7042, y -0.021, z 1.8047 m, roll 0.0001, pitch 0.0003, yaw 179.6654 deg
(`base_to_lidar` option; pass zeros for poses of the base). Scans outside the pose time range are
left out and counted (`scans_outside_ground_truth`). Scans carry no per-point time (the .bin files
have none). Default split, as place-recognition papers use it: map = the sequences ending in 01,
query = those ending in 02 or 03 (of the same place); else map = first, query = the rest.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence as Seq

import numpy as np

from locbench.datasets.common import (_content_lines, _numbers, inside_root, interpolate_poses, read_bin_rows,
                                      resolve_root, retrieval_radii, xyzrpy_to_matrix)
from locbench.errors import DatasetError
from locbench.types import Dataset, Sequence, Splits

BASE_TO_LIDAR = (1.7042, -0.021, 1.8047, np.deg2rad(0.0001), np.deg2rad(0.0003), np.deg2rad(179.6654))
SCAN_FOLDERS = ("sensor_data/Ouster", "Ouster")
POSE_FILE = "global_pose.csv"
ORTHONORMAL_LIMIT = 1e-2  # the csv rounds rotations; worse than this is a broken row


def read_global_pose(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(times s (M,), T_world_base (M, 4, 4)) of a global_pose.csv; rotations re-orthonormalised."""
    stamps, poses = [], []
    for number, text in _content_lines(path):
        values = _numbers(text.replace(",", " "), path, number)
        if len(values) != 13:
            raise DatasetError(f"expected 13 values (time ns + 3x4 pose), got {len(values)}", path=path, line=number)
        m = np.eye(4)
        m[:3, :4] = np.reshape(values[1:], (3, 4))
        u, _, vt = np.linalg.svd(m[:3, :3])
        rotation = u @ vt
        if np.linalg.det(rotation) < 0 or np.max(np.abs(rotation - m[:3, :3])) > ORTHONORMAL_LIMIT:
            raise DatasetError("rotation is not orthonormal (or a reflection)", path=path, line=number)
        m[:3, :3] = rotation
        stamps.append(values[0] * 1e-9)
        poses.append(m)
    if not poses:
        raise DatasetError("pose file is empty", path=path)
    stamps = np.asarray(stamps)
    if np.any(np.diff(stamps) < 0):
        line = int(np.argmax(np.diff(stamps) < 0)) + 2
        raise DatasetError("pose times are not sorted", path=path, line=line)
    return stamps, np.stack(poses)


def load_mulran_sequence(root: Path, folder: Path, t_base_lidar: np.ndarray) -> Sequence:
    scans = next((folder / sub for sub in SCAN_FOLDERS if (folder / sub).is_dir()), None)
    if scans is None:
        raise DatasetError(f"no scan folder ({' or '.join(SCAN_FOLDERS)})", path=folder)
    files = sorted((int(p.stem), p) for p in scans.iterdir() if p.suffix == ".bin" and p.stem.isdigit())
    if not files:
        raise DatasetError("no <unix_ns>.bin scans", path=scans)
    pose_path = folder / POSE_FILE
    if not pose_path.exists():
        raise DatasetError(f"missing {POSE_FILE}", path=folder)
    gt_times, gt_poses = read_global_pose(inside_root(root, pose_path))
    times = np.asarray([ns for ns, _ in files], dtype=np.float64) * 1e-9
    inside = (times >= gt_times[0]) & (times <= gt_times[-1])
    if not inside.any():
        raise DatasetError("no scan lies within the pose time range", path=pose_path)
    kept = [inside_root(root, p) for (_, p), ok in zip(files, inside) if ok]
    poses = interpolate_poses(times[inside], gt_times, gt_poses) @ t_base_lidar[None]
    meta = {"environment": "outdoor", "scans_outside_ground_truth": int((~inside).sum())}
    return Sequence(folder.name, poses, times[inside], lambda j: read_bin_rows(kept[j], 4, frame=j),
                    meta, [str(p) for p in kept])


def load_mulran(path: str | os.PathLike, *, base_to_lidar: Seq[float] | None = None) -> Dataset:
    """Open a MulRan folder of sequences (ROOT/<seq>/global_pose.csv + Ouster scans)."""
    root = resolve_root(path, "mulran")
    folders = sorted(p for p in root.iterdir() if p.is_dir() and (p / POSE_FILE).exists())
    if not folders:
        raise DatasetError(f"no sequence folders with {POSE_FILE}", path=root)
    extrinsic = xyzrpy_to_matrix(BASE_TO_LIDAR if base_to_lidar is None else base_to_lidar)
    seqs = {p.name: load_mulran_sequence(root, p, extrinsic) for p in folders}
    names = list(seqs)
    map_names = tuple(n for n in names if n.endswith("01"))
    places = {n[:-2] for n in map_names}
    query = tuple(n for n in names if n[-2:] in ("02", "03") and n[:-2] in places)
    if not map_names or not query:
        map_names, query = (names[0],), tuple(names[1:]) or (names[0],)
    meta = {"environment": "outdoor", "sensor": "Ouster OS1-64", "root": str(root), **retrieval_radii("outdoor")}
    return Dataset("mulran", seqs, Splits(map_names, (), query), meta)
