"""vReLoc loader (`vreloc:PATH`): ROOT/seq-XX/frame-XXXXXX.bin (float32 in 4 blocks, Oxford
layout, z up) and frame-XXXXXX.pose.txt (T_world_sensor, comma- or space-separated row-major
4x4). Paper split: map/training seq-03, 12, 15, 16; query/test seq-05, 06, 07, 14; validation
seq-13 (not used by the paper; one person walking). Sequences absent from ROOT are left out of
the split; when none of the paper's map sequences is present, every sequence is map and query.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from locbench.datasets.common import (_content_lines, _numbers, check_pose_matrix, inside_root,
                                      read_bin_blocks, resolve_root)
from locbench.environments import retrieval_radii
from locbench.errors import DatasetError
from locbench.types import Dataset, Sequence, Splits

PAPER_SPLITS = {"map": ("seq-03", "seq-12", "seq-15", "seq-16"), "validation": ("seq-13",),
                "query": ("seq-05", "seq-06", "seq-07", "seq-14")}
FRAME_RATE_HZ = 10.0
_FRAME = re.compile(r"^frame-(\d+)\.bin$")


def read_matrix_pose(path: Path) -> np.ndarray:
    """A 4x4 row-major matrix, comma- or whitespace-separated (4 lines of 4, or one line of 16)."""
    values: list[float] = []
    for number, text in _content_lines(path):
        values += _numbers(text.replace(",", " "), path, number)
    if len(values) not in (12, 16):
        raise DatasetError(f"expected a 4x4 matrix (16 numbers), got {len(values)}", path=path)
    m = np.eye(4)
    m[: len(values) // 4] = np.reshape(values, (-1, 4))
    return check_pose_matrix(m, path)


def load_vreloc_sequence(root: Path, folder: Path) -> Sequence:
    frames = sorted((int(m.group(1)), p) for p in folder.iterdir() if (m := _FRAME.match(p.name)))
    if not frames:
        raise DatasetError("no frame-XXXXXX.bin scans", path=folder)
    files = [inside_root(root, p) for _, p in frames]
    poses = []
    for j, scan in enumerate(files):
        pose_path = scan.with_name(scan.name[: -len(".bin")] + ".pose.txt")
        if not pose_path.exists():
            raise DatasetError(f"missing pose file {pose_path.name}", path=scan, frame=j)
        poses.append(read_matrix_pose(inside_root(root, pose_path)))
    times = np.asarray([index for index, _ in frames], dtype=np.float64) / FRAME_RATE_HZ
    return Sequence(folder.name, np.stack(poses), times, lambda j: read_bin_blocks(files[j], frame=j),
                    {"environment": "indoor"}, [str(p) for p in files])


def load_vreloc(path: str | os.PathLike) -> Dataset:
    """Open a vReLoc folder (seq-XX sub-folders)."""
    root = resolve_root(path, "vreloc")
    folders = sorted(p for p in root.iterdir() if p.is_dir() and p.name.startswith("seq-"))
    if not folders:
        raise DatasetError("no seq-XX folders", path=root)
    seqs = {p.name: load_vreloc_sequence(root, p) for p in folders}
    roles = {r: tuple(n for n in names if n in seqs) for r, names in PAPER_SPLITS.items()}
    if not roles["map"]:
        names = tuple(seqs)
        roles = {"map": names, "validation": (), "query": names}
    meta = {"environment": "indoor", "sensor": "Velodyne HDL-32E", "root": str(root),
            "ground_truth": "Vicon (~1 cm)", **retrieval_radii("indoor")}
    return Dataset("vreloc", seqs, Splits(roles["map"], roles["validation"], roles["query"]), meta)
