"""The plain-folder loader (`folder:PATH`), also the layout simulated worlds are written in.

Layout:
    ROOT/
      dataset.json          optional: {"name", "splits": {"map", "validation", "query"},
                            "metadata": {...}, "sequences": {NAME: {"metadata": {...}}}}
      SEQ_A/                one sub-folder per sequence (sorted by name)
        000000.bin ...      scans sorted by file name: .bin (float32 N x 4 rows), .npy (N x 3|4, or
                            records with fields x, y, z[, intensity][, time]), .pcd or .ply
                            (open3d; a time field is read too); also inside SEQ_A/scans/
        poses.txt           optional: T_world_sensor per scan, KITTI 3x4 rows or TUM lines
        times.txt           optional: seconds per scan (else TUM stamps, else 10 Hz from 0)
When ROOT holds scans itself and no sub-folders, it is one sequence named after ROOT.
Without dataset.json the splits are: map = every sequence but the last, query = the last
(a single sequence is both).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from locbench.datasets.common import inside_root, read_bin_rows, read_times, resolve_root
from locbench.posefiles import read_pose_file
from locbench.environments import retrieval_radii
from locbench.errors import DatasetError
from locbench.types import Dataset, Sequence, Splits

SCAN_EXTENSIONS = (".bin", ".npy", ".pcd", ".ply")
MANIFEST = "dataset.json"
DEFAULT_RATE_HZ = 10.0


def read_scan_file(path: Path, frame: int | None = None) -> np.ndarray:
    """Read one scan file by extension: float32 (N, 3|4) in the sensor frame."""
    return read_scan_with_times(path, frame)[0]


def read_scan_with_times(path: Path, frame: int | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Read one scan file: (points float32 (N, 3|4) sensor frame, per-point times (N,) s relative to
    the scan stamp or None). Times come from a record .npy or .pcd field named as in
    `locbench.datasets.pointcloud2.TIME_FIELDS` (integers: ns; floats: s)."""
    ext = path.suffix.lower()
    if ext == ".bin":
        return read_bin_rows(path, 4, frame), None
    if ext == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError) as exc:  # EOFError: an empty file
            raise DatasetError(f"not a readable .npy array ({exc or type(exc).__name__})",
                               path=path, frame=frame) from exc
        if isinstance(arr, np.ndarray) and arr.dtype.names:
            return _from_records(arr, path, frame)
        if not isinstance(arr, np.ndarray) or not (np.issubdtype(arr.dtype, np.floating)
                                                   or np.issubdtype(arr.dtype, np.integer)):
            raise DatasetError(f"expected a real-valued numeric array, got dtype {getattr(arr, 'dtype', '?')}",
                               path=path, frame=frame)
        if arr.ndim != 2 or arr.shape[1] not in (3, 4):
            raise DatasetError(f"expected an (N, 3) or (N, 4) array, got shape {arr.shape}",
                               path=path, frame=frame)
        return arr.astype(np.float32, copy=False), None
    if ext in (".pcd", ".ply"):
        return _read_with_open3d(path, frame)
    raise DatasetError(f"unsupported scan extension {ext!r} (supported: {', '.join(SCAN_EXTENSIONS)})",
                       path=path, frame=frame)


def _times_of(fields: dict[str, np.ndarray]) -> np.ndarray | None:
    from locbench.datasets.pointcloud2 import TIME_FIELDS, seconds_from_time_field

    name = next((n for n in TIME_FIELDS if n in fields), None)
    return None if name is None else seconds_from_time_field(np.asarray(fields[name]).reshape(-1), 0.0)


def _from_records(arr: np.ndarray, path: Path, frame: int | None) -> tuple[np.ndarray, np.ndarray | None]:
    names = arr.dtype.names or ()
    missing = [a for a in ("x", "y", "z") if a not in names]
    if missing or arr.ndim != 1:
        raise DatasetError(f"a record .npy needs 1-D records with fields x, y, z (got fields {list(names)}, "
                           f"shape {arr.shape})", path=path, frame=frame)
    columns = ["x", "y", "z"] + (["intensity"] if "intensity" in names else [])
    points = np.stack([arr[c].astype(np.float32) for c in columns], axis=1)
    return points, _times_of({n: arr[n] for n in names})


def _read_with_open3d(path: Path, frame: int | None) -> tuple[np.ndarray, np.ndarray | None]:
    import open3d as o3d

    cloud = o3d.t.io.read_point_cloud(str(path))
    if "positions" not in cloud.point or len(cloud.point.positions) == 0:
        raise DatasetError("no points could be read (empty or malformed file)", path=path, frame=frame)
    xyz = cloud.point.positions.numpy().astype(np.float32)
    fields = {key: cloud.point[key].numpy() for key in cloud.point}
    times = _times_of(fields)
    for key in ("intensity", "intensities", "reflectance"):
        if key in fields:
            intensity = fields[key].reshape(-1, 1).astype(np.float32)
            return np.hstack([xyz, intensity]), times
    return xyz, times


def write_scan_file(stem: Path, points: np.ndarray, point_times: np.ndarray | None = None) -> Path:
    """Write one scan as `stem.bin` (float32 N x 4 rows) or, with per-point times or without
    intensity, `stem.npy` (records x, y, z[, intensity] float32, time float64 s). Returns the path."""
    points = np.asarray(points, dtype=np.float32)
    if point_times is None and points.shape[1] == 4:
        path = stem.with_suffix(".bin")
        points.astype("<f4").tofile(path)
        return path
    columns = ["x", "y", "z", "intensity"][: points.shape[1]]
    fields = [(c, "<f4") for c in columns] + ([("time", "<f8")] if point_times is not None else [])
    records = np.empty(len(points), dtype=fields)
    for i, c in enumerate(columns):
        records[c] = points[:, i]
    if point_times is not None:
        records["time"] = point_times
    path = stem.with_suffix(".npy")
    np.save(path, records)
    return path


def _scan_files(root: Path, folder: Path) -> list[Path]:
    base = folder
    for sub in ("scans", "velodyne"):
        if (folder / sub).is_dir():
            base = folder / sub
            break
    files = sorted(p for p in base.iterdir() if p.suffix.lower() in SCAN_EXTENSIONS and p.is_file())
    stems: dict[str, Path] = {}
    for p in files:
        if p.stem in stems:
            raise DatasetError(f"two scan files share the name {p.stem!r} ({stems[p.stem].name}, {p.name})",
                               path=base)
        stems[p.stem] = p
        inside_root(root, p)
    return files


def load_folder_sequence(root: Path, folder: Path, name: str, metadata: dict | None = None) -> Sequence:
    """One sequence folder: scans sorted by name, optional poses.txt and times.txt."""
    files = _scan_files(root, folder)
    if not files:
        raise DatasetError(f"no scan files ({', '.join(SCAN_EXTENSIONS)})", path=folder)
    poses, stamps = None, None
    pose_path = folder / "poses.txt"
    if pose_path.exists():
        poses, stamps, _ = read_pose_file(inside_root(root, pose_path))
        if len(poses) != len(files):
            raise DatasetError(f"{len(poses)} poses for {len(files)} scans in {folder.name}/",
                               path=pose_path, line=min(len(poses), len(files)) + 1)
    times_path = folder / "times.txt"
    if times_path.exists():
        stamps = read_times(inside_root(root, times_path))
        if len(stamps) != len(files):
            raise DatasetError(f"{len(stamps)} timestamps for {len(files)} scans in {folder.name}/",
                               path=times_path, line=min(len(stamps), len(files)) + 1)
    if stamps is None:
        stamps = np.arange(len(files)) / DEFAULT_RATE_HZ
    sources = [str(p) for p in files]

    def load_points(j: int) -> tuple[np.ndarray, np.ndarray | None]:
        return read_scan_with_times(files[j], frame=j)

    return Sequence(name, poses, stamps, load_points, dict(metadata or {}), sources)


def _read_manifest(root: Path) -> dict[str, Any]:
    path = root / MANIFEST
    if not path.exists():
        return {}
    try:
        data = json.loads(inside_root(root, path).read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(f"not valid JSON: {exc.msg}", path=path, line=exc.lineno) from None
    if not isinstance(data, dict):
        raise DatasetError("the top level must be an object", path=path)
    unknown = set(data) - {"name", "splits", "metadata", "sequences"}
    if unknown:
        raise DatasetError(f"unknown keys {sorted(unknown)} (allowed: name, splits, metadata, sequences)",
                           path=path)
    return data


def load_folder(path: str | os.PathLike, *, name: str | None = None,
                metadata: dict[str, Any] | None = None) -> Dataset:
    """Open a plain-folder dataset (layout in the module docstring). Frames load lazily."""
    root = resolve_root(path, "folder")
    manifest = _read_manifest(root)
    folders = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    seq_folders = [p for p in folders if _scan_files(root, p)]
    if not seq_folders:
        if _scan_files(root, root):
            seq_folders = [root]
        else:
            raise DatasetError(f"no sequence folders with scans ({', '.join(SCAN_EXTENSIONS)}) found",
                               path=root)
    meta = {"environment": "outdoor", "sensor": "unknown"}
    meta.update(manifest.get("metadata", {}))
    meta.update(metadata or {})
    for key, value in retrieval_radii(meta["environment"], meta.get("radius_scale")).items():
        meta.setdefault(key, value)
    seq_meta = manifest.get("sequences", {})
    sequences = {}
    for folder in seq_folders:
        seq_name = folder.name
        m = {"environment": meta["environment"]}
        m.update(seq_meta.get(seq_name, {}).get("metadata", {}))
        sequences[seq_name] = load_folder_sequence(root, folder, seq_name, m)
    names = list(sequences)
    if "splits" in manifest:
        s = manifest["splits"]
        splits = Splits(tuple(s.get("map", ())), tuple(s.get("validation", ())), tuple(s.get("query", ())))
    elif len(names) == 1:
        splits = Splits(tuple(names), (), tuple(names))
    else:
        splits = Splits(tuple(names[:-1]), (), (names[-1],))
    meta["root"] = str(root)
    return Dataset(name or manifest.get("name") or root.name, sequences, splits, meta)


def write_manifest(root: Path, name: str, splits: Splits, metadata: dict[str, Any],
                   sequence_metadata: dict[str, dict[str, Any]]) -> None:
    """Write dataset.json (used by the simulated worlds; handy for users' own folders)."""
    data = {"name": name,
            "splits": {"map": list(splits.map), "validation": list(splits.validation),
                       "query": list(splits.query)},
            "metadata": metadata,
            "sequences": {k: {"metadata": v} for k, v in sequence_metadata.items()}}
    (root / MANIFEST).write_text(json.dumps(data, indent=1, default=str))


def write_folder_dataset(dataset: Dataset, root: Path, *, progress: bool = False) -> dict[str, int]:
    """Write every sequence of `dataset` into the folder layout under `root` (which must not exist or
    be empty): scans via `write_scan_file`, poses.txt (KITTI 3x4), times.txt, dataset.json with the
    splits and metadata. Frames are read (decoded) once each. Returns {sequence: frames written}."""
    from locbench.datasets.common import write_times
    from locbench.posefiles import write_kitti_poses
    from locbench.progress import progress_bar

    root = Path(root)
    if root.exists() and any(root.iterdir()):
        raise DatasetError("the destination exists and is not empty", path=root)
    for seq_name in dataset.sequences:
        if not seq_name or "/" in seq_name or seq_name.startswith("."):
            raise DatasetError(f"sequence name {seq_name!r} cannot be a folder name", path=root)
    root.mkdir(parents=True, exist_ok=True)
    total = sum(len(seq) for seq in dataset.sequences.values())
    written: dict[str, int] = {}
    with progress_bar(total, progress, f"convert {dataset.name}") as bar:
        for seq_name, seq in dataset.sequences.items():
            folder = root / seq_name
            folder.mkdir()
            for i in range(len(seq)):
                frame = seq[i]
                write_scan_file(folder / f"{i:06d}", frame.points, frame.point_times)
                bar.update()
            if seq.poses is not None:
                write_kitti_poses(folder / "poses.txt", seq.frame_poses)
            write_times(folder / "times.txt", seq.frame_timestamps)
            written[seq_name] = len(seq)
    metadata = {k: v for k, v in dataset.metadata.items() if k not in ("root", "cache_folder", "generated_now")}
    metadata["converted_from"] = dataset.name
    write_manifest(root, dataset.name, dataset.splits, metadata,
                   {name: dict(seq.metadata) for name, seq in dataset.sequences.items()})
    return written
