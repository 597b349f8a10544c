"""Shared helpers of the loaders: safe paths, pose/time files, scan readers (numpy only).

Every reader raises DatasetError naming the file and the line or frame that is wrong.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from locbench.errors import DatasetError
# kept for plugins written against 0.1 (the implementations live in locbench.environments, .geometry):
from locbench.environments import OUTDOOR_RADII as OUTDOOR_RADII
from locbench.environments import retrieval_radii as retrieval_radii
from locbench.geometry import euler_to_rotation as euler_to_rotation
from locbench.geometry import interpolate_poses as interpolate_poses
from locbench.geometry import xyzrpy_to_matrix as xyzrpy_to_matrix
from locbench.posefiles import _content_lines, _numbers, check_pose_matrix  # noqa: F401 - loaders use them

def resolve_root(path: str | os.PathLike | None, kind: str) -> Path:
    """The dataset root as an absolute, existing directory."""
    if path is None:
        raise DatasetError(f"the {kind} loader needs a path ({kind}:PATH)")
    root = Path(path).expanduser()
    if not root.is_dir():
        raise DatasetError(f"{kind} dataset folder does not exist or is not a folder", path=root)
    return root.resolve()


def inside_root(root: Path, path: Path) -> Path:
    """`path` resolved (symlinks followed); DatasetError when it points outside `root`."""
    resolved = Path(path).resolve()
    try:
        resolved.relative_to(root)
    except ValueError:
        raise DatasetError(f"resolves to {resolved}, outside the dataset root {root}", path=path) from None
    return resolved


def read_times(path: Path) -> np.ndarray:
    """One timestamp (s) per line (the first number of the line), strictly increasing: a duplicated
    or decreasing stamp is a DatasetError naming the file and the line."""
    stamps: list[float] = []
    previous = 0
    for number, text in _content_lines(path):
        value = _numbers(text, path, number)[0]
        if stamps and not value > stamps[-1]:
            raise DatasetError(f"timestamp {value!r} does not increase (line {previous} has {stamps[-1]!r}): "
                               "duplicated or out-of-order scans", path=path, line=number)
        stamps.append(value)
        previous = number
    return np.asarray(stamps, dtype=np.float64)


def write_times(path: Path, timestamps: np.ndarray) -> None:
    np.savetxt(path, np.asarray(timestamps, dtype=np.float64), fmt="%.6f")


def read_bin_rows(path: Path, columns: int = 4, frame: int | None = None) -> np.ndarray:
    """float32 scan stored row by row (x, y, z, intensity per point), as KITTI's velodyne .bin."""
    size = _file_size(path, frame)
    if size == 0 or size % (4 * columns):
        raise DatasetError(f"size {size} bytes is not a positive multiple of {4 * columns} "
                           f"({columns} float32 per point): truncated or wrong format", path=path, frame=frame)
    return np.fromfile(path, dtype="<f4").reshape(-1, columns)


def read_bin_blocks(path: Path, frame: int | None = None) -> np.ndarray:
    """float32 scan stored in 4 blocks (all x, all y, all z, all intensity): the Oxford Radar
    RobotCar / vReLoc layout. Returns (N, 4)."""
    size = _file_size(path, frame)
    if size == 0 or size % 16:
        raise DatasetError(f"size {size} bytes is not a positive multiple of 16 (4 blocks of float32): "
                           "truncated or wrong format", path=path, frame=frame)
    return np.ascontiguousarray(np.fromfile(path, dtype="<f4").reshape(4, -1).T)


def _file_size(path: Path, frame: int | None) -> int:
    try:
        return path.stat().st_size
    except OSError as exc:
        raise DatasetError(f"cannot read scan ({exc.strerror})", path=path, frame=frame) from exc
