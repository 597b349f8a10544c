"""Oxford Radar RobotCar loader (`oxford:PATH`), Velodyne HDL-32E left.

Layout: ROOT/<run>/velodyne_left/<unix_us>.bin (float32 in 4 blocks: all x, y, z, intensity) or
<unix_us>.png (raw 106 x N image, decoded as the SDK does), ROOT/<run>/velodyne_left.timestamps
(`<unix_us> <chunk>` lines; else the file names), ROOT/<run>/gps/ins.csv (header row; northing,
easting, down, roll, pitch, yaw). Optional ROOT/extrinsics/{velodyne_left,ins}.txt (x y z roll
pitch yaw) override the SDK's values. Scan pose: T_world_velo = T_world_ins(t) . T_stereo_ins^-1 .
T_stereo_velo, with T_world_ins interpolated at the scan time (lerp translation, slerp rotation;
not the SDK's zero-order hold). World frame: UTM northing, easting, down (metres).
Scans outside the INS time range are left out (counted in the sequence metadata).
Default split: FULL1-9 of the paper (4 train, 1 validation, 4 test), restricted to runs present.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from locbench.datasets.common import (_content_lines, _numbers, inside_root, read_bin_blocks, read_times,
                                      resolve_root)
from locbench.environments import retrieval_radii
from locbench.errors import DatasetError
from locbench.geometry import interpolate_poses, xyzrpy_to_matrix
from locbench.types import Dataset, Sequence, Splits

FULL_SPLITS = {
    "map": ("2019-01-11-14-02-26", "2019-01-14-12-05-52", "2019-01-14-14-48-55", "2019-01-18-15-20-12"),
    "validation": ("2019-01-15-14-24-38",),
    "query": ("2019-01-10-11-46-21", "2019-01-15-13-06-37", "2019-01-17-14-03-00", "2019-01-18-14-14-42"),
}
VELODYNE_LEFT_EXTRINSICS = (-0.60072, -0.34077, -0.26837, -0.0053948, -0.041998, -3.1337)
INS_EXTRINSICS = (-1.7132, 0.1181, 1.1948, -0.0125, 0.0400, 0.0050)
HDL32E_ELEVATIONS = np.array([-0.1862, -0.1628, -0.1396, -0.1164, -0.0930, -0.0698, -0.0466, -0.0232,
                              0.0, 0.0232, 0.0466, 0.0698, 0.0930, 0.1164, 0.1396, 0.1628, 0.1862,
                              0.2094, 0.2327, 0.2560, 0.2793, 0.3025, 0.3259, 0.3491, 0.3723, 0.3957,
                              0.4189, 0.4421, 0.4655, 0.4887, 0.5119, 0.5353])[:, None]
HDL32E_RANGE_RESOLUTION_M = 0.002
HDL32E_MINIMUM_RANGE_M = 1.0
HDL32E_BASE_TO_FIRE_HEIGHT_M = 0.090805


def decode_velodyne_png(path: Path, frame: int | None = None) -> np.ndarray:
    """Points (N, 4) (x, y, z, intensity) of a raw velodyne .png (106 x columns, uint8)."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            raw = np.asarray(im)
    except (OSError, ValueError, SyntaxError) as exc:  # Pillow raises all three for corrupt files
        raise DatasetError(f"not a readable PNG ({exc})", path=path, frame=frame) from exc
    if raw.ndim != 2 or raw.shape[0] != 106 or raw.dtype != np.uint8:
        raise DatasetError(f"expected a 106 x N uint8 raw velodyne image, got {raw.shape} {raw.dtype}",
                           path=path, frame=frame)
    intensities = raw[:32].astype(np.float32)
    ranges = np.ascontiguousarray(raw[32:96].T).view("<u2").T * HDL32E_RANGE_RESOLUTION_M
    angles = np.ascontiguousarray(raw[96:98].T).view("<u2").T * (2.0 * np.pi / 36000.0)
    valid = ranges > HDL32E_MINIMUM_RANGE_M
    z = np.sin(HDL32E_ELEVATIONS) * ranges - HDL32E_BASE_TO_FIRE_HEIGHT_M
    xy = np.cos(HDL32E_ELEVATIONS) * ranges
    x = np.sin(angles) * xy
    y = -np.cos(angles) * xy
    return np.column_stack([x[valid], y[valid], z[valid], intensities[valid]]).astype(np.float32)


def read_ins(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(timestamps s (M,), T_world_ins (M, 4, 4)) from gps/ins.csv (header row required)."""
    lines = list(_content_lines(path))
    if len(lines) < 2:
        raise DatasetError("needs a header row and at least one sample", path=path)
    header = [h.strip() for h in lines[0][1].split(",")]
    needed = ("timestamp", "northing", "easting", "down", "roll", "pitch", "yaw")
    missing = [c for c in needed if c not in header]
    if missing:
        raise DatasetError(f"missing columns {missing} in the header", path=path, line=lines[0][0])
    cols = [header.index(c) for c in needed]
    stamps, poses = [], []
    for number, text in lines[1:]:
        parts = text.split(",")
        if len(parts) != len(header):
            raise DatasetError(f"{len(parts)} fields, the header has {len(header)}", path=path, line=number)
        values = _numbers(",".join(parts[c] for c in cols), path, number, sep=",")
        stamps.append(values[0] * 1e-6)
        poses.append(xyzrpy_to_matrix(values[1:]))
    return np.asarray(stamps), np.stack(poses)


def _extrinsics(root: Path, name: str, default: tuple[float, ...]) -> np.ndarray:
    path = root / "extrinsics" / f"{name}.txt"
    if not path.exists():
        return xyzrpy_to_matrix(default)
    for number, text in _content_lines(inside_root(root, path)):
        values = _numbers(text, path, number)
        if len(values) != 6:
            raise DatasetError(f"expected 6 numbers (x y z roll pitch yaw), got {len(values)}",
                               path=path, line=number)
        return xyzrpy_to_matrix(values)
    raise DatasetError("empty extrinsics file", path=path)


def load_oxford_run(root: Path, folder: Path, t_ins_velo: np.ndarray) -> Sequence:
    scans_dir = folder / "velodyne_left"
    files = sorted(p for p in scans_dir.iterdir() if p.suffix in (".bin", ".png"))
    by_stamp: dict[int, Path] = {}
    for p in files:
        try:
            stamp = int(p.stem)
        except ValueError:
            raise DatasetError("scan file name is not a unix timestamp in microseconds", path=p) from None
        if stamp in by_stamp and by_stamp[stamp].suffix == ".bin":
            continue  # prefer the converted .bin over the raw .png of the same scan
        by_stamp[stamp] = inside_root(root, p)
    stamps_path = folder / "velodyne_left.timestamps"
    if stamps_path.exists():
        listed = [int(round(s)) for s in read_times(inside_root(root, stamps_path))]
        missing = [s for s in listed if s not in by_stamp]
        if missing:
            raise DatasetError(f"{len(missing)} listed scans have no file, e.g. {missing[0]}",
                               path=stamps_path)
    else:
        listed = sorted(by_stamp)
    if not listed:
        raise DatasetError("no velodyne_left scans (.bin or .png)", path=scans_dir)
    ins_path = folder / "gps" / "ins.csv"
    if not ins_path.exists():
        raise DatasetError("missing gps/ins.csv (ground truth)", path=folder)
    ins_times, ins_poses = read_ins(inside_root(root, ins_path))
    times = np.asarray(listed, dtype=np.float64) * 1e-6
    inside = (times >= ins_times.min()) & (times <= ins_times.max())
    kept = [s for s, ok in zip(listed, inside) if ok]
    if not kept:
        raise DatasetError("no scan lies within the INS time range", path=ins_path)
    poses = interpolate_poses(times[inside], ins_times, ins_poses) @ t_ins_velo[None]
    files = [by_stamp[s] for s in kept]

    def load_points(j: int) -> np.ndarray:
        p = files[j]
        return read_bin_blocks(p, frame=j) if p.suffix == ".bin" else decode_velodyne_png(p, frame=j)

    meta = {"environment": "outdoor", "scans_outside_ins": int((~inside).sum())}
    return Sequence(folder.name, poses, times[inside], load_points, meta, [str(p) for p in files])


def load_oxford(path: str | os.PathLike) -> Dataset:
    """Open an Oxford Radar RobotCar folder of runs (each with velodyne_left/ and gps/ins.csv)."""
    root = resolve_root(path, "oxford")
    runs = sorted(p for p in root.iterdir() if p.is_dir() and (p / "velodyne_left").is_dir())
    if not runs:
        raise DatasetError("no run folders with velodyne_left/", path=root)
    t_stereo_velo = _extrinsics(root, "velodyne_left", VELODYNE_LEFT_EXTRINSICS)
    t_stereo_ins = _extrinsics(root, "ins", INS_EXTRINSICS)
    t_ins_velo = np.linalg.inv(t_stereo_ins) @ t_stereo_velo
    seqs = {p.name: load_oxford_run(root, p, t_ins_velo) for p in runs}
    roles = {r: tuple(n for n in names if n in seqs) for r, names in FULL_SPLITS.items()}
    if not roles["map"]:
        names = list(seqs)
        roles = {"map": (names[0],), "validation": (), "query": tuple(names[1:]) or (names[0],)}
    meta = {"environment": "outdoor", "sensor": "Velodyne HDL-32E (left)", "root": str(root),
            "world_frame": "UTM northing, easting, down", **retrieval_radii("outdoor")}
    return Dataset("oxford", seqs, Splits(roles["map"], roles["validation"], roles["query"]), meta)
