"""NCLT loader (`nclt:PATH`), Velodyne HDL-32E synchronised scans.

Layout: ROOT/<date>/velodyne_sync/<utime>.bin (8-byte records: uint16 x, y, z with
value = raw * 0.005 - 100 m, uint8 intensity, uint8 laser id) and the ground truth
groundtruth_<date>.csv (utime, x, y, z, roll, pitch, yaw of the body; no header) either in
ROOT/<date>/ or ROOT/. Scan pose: T_world_body(t) interpolated (lerp + slerp) at the scan time,
times T_body_velodyne (the devkit's x_body_vel = 0.002, -0.004, -0.957 m, roll 0.807, pitch 0.166,
yaw -90.703 deg; pass body_to_velodyne=(0, 0, 0, 0, 0, 0) for poses of the body). Rows with NaN
are skipped; scans outside the ground-truth time range are left out (counted in metadata).
Default split (as PosePN++ / HypLiLoc): map 2012-01-22, 2012-02-02, 2012-02-18, 2012-05-11;
query 2012-02-12, 2012-02-19, 2012-03-31, 2012-05-26 (those present); else first / rest.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence as Seq

import numpy as np

from locbench.datasets.common import _content_lines, inside_root, resolve_root
from locbench.environments import retrieval_radii
from locbench.errors import DatasetError
from locbench.geometry import interpolate_poses, xyzrpy_to_matrix
from locbench.types import Dataset, Sequence, Splits

BODY_TO_VELODYNE = (0.002, -0.004, -0.957, np.deg2rad(0.807), np.deg2rad(0.166), np.deg2rad(-90.703))
SPLITS = {"map": ("2012-01-22", "2012-02-02", "2012-02-18", "2012-05-11"), "validation": (),
          "query": ("2012-02-12", "2012-02-19", "2012-03-31", "2012-05-26")}
RECORD = np.dtype([("x", "<u2"), ("y", "<u2"), ("z", "<u2"), ("intensity", "u1"), ("laser", "u1")])


def read_nclt_scan(path: Path, frame: int | None = None) -> np.ndarray:
    """Points (N, 4) (x, y, z m, intensity 0-255) of a velodyne_sync .bin."""
    size = path.stat().st_size if path.exists() else -1
    if size <= 0 or size % RECORD.itemsize:
        raise DatasetError(f"size {size} bytes is not a positive multiple of 8 (NCLT records): "
                           "truncated or wrong format", path=path, frame=frame)
    raw = np.fromfile(path, dtype=RECORD)
    out = np.empty((len(raw), 4), dtype=np.float32)
    for i, key in enumerate(("x", "y", "z")):
        out[:, i] = raw[key] * 0.005 - 100.0
    out[:, 3] = raw["intensity"]
    return out


def read_ground_truth(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(times s (M,), T_world_body (M, 4, 4)), skipping rows with NaN."""
    stamps, poses = [], []
    for number, text in _content_lines(path):
        parts = text.split(",")
        if len(parts) < 7:
            raise DatasetError(f"expected 7 comma-separated values, got {len(parts)}", path=path, line=number)
        try:
            values = [float(x) for x in parts[:7]]
        except ValueError:
            if number == 1:
                continue  # a header row
            raise DatasetError(f"not numbers: {text[:80]!r}", path=path, line=number) from None
        if not np.all(np.isfinite(values)):
            continue
        stamps.append(values[0] * 1e-6)
        poses.append(xyzrpy_to_matrix(values[1:]))
    if not poses:
        raise DatasetError("no finite ground-truth rows", path=path)
    return np.asarray(stamps), np.stack(poses)


def load_nclt_session(root: Path, folder: Path, t_body_velo: np.ndarray) -> Sequence:
    scans = folder / "velodyne_sync"
    files = sorted((int(p.stem), p) for p in scans.iterdir() if p.suffix == ".bin" and p.stem.isdigit())
    if not files:
        raise DatasetError("no <utime>.bin scans", path=scans)
    gt_name = f"groundtruth_{folder.name}.csv"
    gt_path = folder / gt_name if (folder / gt_name).exists() else root / gt_name
    if not gt_path.exists():
        raise DatasetError(f"missing ground truth {gt_name} (looked in {folder} and {root})", path=folder)
    gt_times, gt_poses = read_ground_truth(inside_root(root, gt_path))
    times = np.asarray([u for u, _ in files], dtype=np.float64) * 1e-6
    inside = (times >= gt_times.min()) & (times <= gt_times.max())
    if not inside.any():
        raise DatasetError("no scan lies within the ground-truth time range", path=gt_path)
    kept = [inside_root(root, p) for (_, p), ok in zip(files, inside) if ok]
    poses = interpolate_poses(times[inside], gt_times, gt_poses) @ t_body_velo[None]
    meta = {"environment": "outdoor", "scans_outside_ground_truth": int((~inside).sum())}
    return Sequence(folder.name, poses, times[inside], lambda j: read_nclt_scan(kept[j], frame=j),
                    meta, [str(p) for p in kept])


def load_nclt(path: str | os.PathLike, *, body_to_velodyne: Seq[float] | None = None) -> Dataset:
    """Open an NCLT folder of sessions (ROOT/<date>/velodyne_sync/)."""
    root = resolve_root(path, "nclt")
    sessions = sorted(p for p in root.iterdir() if p.is_dir() and (p / "velodyne_sync").is_dir())
    if not sessions:
        raise DatasetError("no session folders with velodyne_sync/", path=root)
    extrinsic = xyzrpy_to_matrix(BODY_TO_VELODYNE if body_to_velodyne is None else body_to_velodyne)
    seqs = {p.name: load_nclt_session(root, p, extrinsic) for p in sessions}
    roles = {r: tuple(n for n in names if n in seqs) for r, names in SPLITS.items()}
    if not roles["map"]:
        names = list(seqs)
        roles = {"map": (names[0],), "validation": (), "query": tuple(names[1:]) or (names[0],)}
    meta = {"environment": "outdoor", "sensor": "Velodyne HDL-32E", "root": str(root),
            **retrieval_radii("outdoor")}
    return Dataset("nclt", seqs, Splits(roles["map"], roles["validation"], roles["query"]), meta)
