"""Shared helpers of the loaders: safe paths, pose/time files, scan readers (numpy only).

Every reader raises DatasetError naming the file and the line or frame that is wrong.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable

import numpy as np

from locbench.errors import DatasetError
from locbench.geometry import quaternion_to_rotation
# kept for plugins written against 0.1 (the implementations live in locbench.environments, .geometry):
from locbench.environments import OUTDOOR_RADII as OUTDOOR_RADII
from locbench.environments import retrieval_radii as retrieval_radii
from locbench.geometry import euler_to_rotation as euler_to_rotation
from locbench.geometry import interpolate_poses as interpolate_poses
from locbench.geometry import xyzrpy_to_matrix as xyzrpy_to_matrix
from locbench.types import pose_problem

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


def check_pose_matrix(matrix: np.ndarray, path: Path, line: int | None = None,
                      frame: int | None = None) -> np.ndarray:
    problem = pose_problem(matrix)
    if problem:
        raise DatasetError(problem, path=path, line=line, frame=frame)
    return matrix


def _numbers(text: str, path: Path, line: int, sep: str | None = None) -> list[float]:
    try:
        values = [float(x) for x in (text.split(sep) if sep else text.split())]
    except ValueError:
        raise DatasetError(f"not a list of numbers: {text.strip()[:80]!r}", path=path, line=line) from None
    if not all(np.isfinite(values)):
        raise DatasetError("non-finite value (nan or inf)", path=path, line=line)
    return values


def _content_lines(path: Path) -> Iterable[tuple[int, str]]:
    try:
        text = path.read_text()
    except OSError as exc:
        raise DatasetError(f"cannot read ({exc.strerror})", path=path) from exc
    except UnicodeDecodeError:
        raise DatasetError("not a text file", path=path) from None
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            yield number, stripped


def read_pose_file(path: Path) -> tuple[np.ndarray, np.ndarray | None, str]:
    """Read KITTI (12 numbers: 3x4 row-major) or TUM (`t tx ty tz qx qy qz qw`) lines.

    Returns poses (M, 4, 4), timestamps (M,) for TUM (else None) and the format name."""
    poses, stamps, fmt = [], [], None
    for number, text in _content_lines(path):
        values = _numbers(text.replace(",", " "), path, number)
        kind = {12: "kitti", 8: "tum"}.get(len(values))
        if kind is None:
            raise DatasetError(f"expected 12 numbers (KITTI 3x4) or 8 (TUM), got {len(values)}",
                               path=path, line=number)
        if fmt is None:
            fmt = kind
        elif kind != fmt:
            raise DatasetError(f"mixes {fmt} and {kind} lines", path=path, line=number)
        m = np.eye(4)
        if kind == "kitti":
            m[:3, :4] = np.reshape(values, (3, 4))
        else:
            q_xyzw = np.asarray(values[4:8])
            norm = np.linalg.norm(q_xyzw)
            if abs(norm - 1.0) > 1e-3:
                raise DatasetError(f"quaternion norm is {norm:.6f}, not 1", path=path, line=number)
            m[:3, :3] = quaternion_to_rotation(np.r_[q_xyzw[3], q_xyzw[:3]])
            m[:3, 3] = values[1:4]
            if stamps and not values[0] > stamps[-1][0]:
                raise DatasetError(f"timestamp {values[0]!r} does not increase (the line before, "
                                   f"{stamps[-1][1]}, has {stamps[-1][0]!r}): duplicated or out-of-order scans",
                                   path=path, line=number)
            stamps.append((values[0], number))
        poses.append(check_pose_matrix(m, path, line=number))
    if not poses:
        raise DatasetError("pose file is empty", path=path)
    return np.stack(poses), (np.asarray([t for t, _ in stamps]) if fmt == "tum" else None), fmt or "kitti"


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


def write_kitti_poses(path: Path, poses: np.ndarray) -> None:
    """Write (M, 4, 4) poses as KITTI 3x4 row-major lines."""
    rows = np.asarray(poses)[:, :3, :4].reshape(len(poses), 12)
    np.savetxt(path, rows, fmt="%.9g")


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
