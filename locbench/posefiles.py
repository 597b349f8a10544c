"""KITTI and TUM pose files, read and written in one place (like evo's `file_interface`).

KITTI: one pose per line, 12 numbers, the row-major 3x4 of T_world_sensor. TUM: `t tx ty tz qx qy
qz qw` (seconds, metres, quaternion x-y-z-w). The loaders, the simulator, the run folder and the
reports all use these functions.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np

from locbench.errors import DatasetError, ResultsError
from locbench.geometry import quaternion_to_rotation, rotation_to_quaternion
from locbench.types import pose_problem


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


def _numbers(text: str, path: Path, line: int, sep: str | None = None) -> list[float]:
    try:
        values = [float(x) for x in (text.split(sep) if sep else text.split())]
    except ValueError:
        raise DatasetError(f"not a list of numbers: {text.strip()[:80]!r}", path=path, line=line) from None
    if not all(np.isfinite(values)):
        raise DatasetError("non-finite value (nan or inf)", path=path, line=line)
    return values


def check_pose_matrix(matrix: np.ndarray, path: Path, line: int | None = None,
                      frame: int | None = None) -> np.ndarray:
    problem = pose_problem(matrix)
    if problem:
        raise DatasetError(problem, path=path, line=line, frame=frame)
    return matrix


def read_pose_file(path: Path) -> tuple[np.ndarray, np.ndarray | None, str]:
    """Read KITTI (12 numbers: 3x4 row-major) or TUM (`t tx ty tz qx qy qz qw`) lines.

    Returns poses (M, 4, 4), timestamps (M,) for TUM (else None) and the format name. TUM stamps
    must increase strictly; any bad line is a DatasetError naming the file and line."""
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


def write_kitti_poses(path: Path, poses: np.ndarray, fmt: str = "%.9g") -> None:
    """Write (M, 4, 4) poses as KITTI 3x4 row-major lines (`fmt` per number)."""
    rows = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)[:, :3, :4].reshape(-1, 12)
    np.savetxt(path, rows, fmt=fmt)


def kitti_text(poses: list[np.ndarray]) -> str:
    """KITTI lines (%.9e) of 4x4 poses, as the run folder writes them."""
    return "".join(" ".join(f"{v:.9e}" for v in np.asarray(m)[:3, :4].reshape(-1)) + "\n" for m in poses)


def tum_text(timestamps: list[float], poses: list[np.ndarray]) -> str:
    """TUM lines (`t tx ty tz qx qy qz qw`, %.9f) of timestamped 4x4 poses."""
    lines = []
    for t, m in zip(timestamps, poses):
        q = rotation_to_quaternion(np.asarray(m)[:3, :3])
        x, y, z = np.asarray(m)[:3, 3]
        lines.append(f"{t:.9f} {x:.9f} {y:.9f} {z:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f} {q[0]:.9f}\n")
    return "".join(lines)


def read_kitti_poses(path: str | Path) -> np.ndarray:
    """Poses (K, 4, 4) from a KITTI pose file (12 numbers per line, row-major 3x4)."""
    p = Path(path)
    try:
        data = np.loadtxt(p, ndmin=2)
    except FileNotFoundError:
        raise ResultsError(f"{p}: pose file not found") from None
    except ValueError as exc:
        raise ResultsError(f"{p}: not a KITTI pose file ({exc})") from None
    if data.size == 0:
        return np.zeros((0, 4, 4))
    if data.shape[1] != 12:
        raise ResultsError(f"{p}: KITTI pose lines need 12 numbers, got {data.shape[1]}")
    poses = np.tile(np.eye(4), (len(data), 1, 1))
    poses[:, :3, :] = data.reshape(-1, 3, 4)
    return poses
