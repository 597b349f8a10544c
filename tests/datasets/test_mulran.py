"""The MulRan loader on files written in the published layout (Ouster .bin + global_pose.csv)."""

from __future__ import annotations

import numpy as np
import pytest

from locbench.datasets.common import interpolate_poses, xyzrpy_to_matrix
from locbench.datasets.loaders import open_loader
from locbench.datasets.mulran import BASE_TO_LIDAR, load_mulran
from locbench.errors import ConfigError, DatasetError
from locbench.registry import DatasetOptions

T0_NS = 1_566_535_000_000_000_000  # a 2019 unix time in ns, as MulRan names its scans


def write_mulran_sequence(root, name, scans=4, pose_rows=12, nested=True, seed=0):
    rng = np.random.default_rng(seed)
    folder = root / name
    scan_dir = folder / ("sensor_data/Ouster" if nested else "Ouster")
    scan_dir.mkdir(parents=True)
    # poses at 10 Hz from T0 - 0.2 s; scans at 10 Hz from T0 + 0.05 s, one beyond the last pose
    pose_ns = T0_NS - 200_000_000 + 100_000_000 * np.arange(pose_rows)
    poses = np.stack([xyzrpy_to_matrix((353_000 + 3.0 * k, 4_026_000 + 0.5 * k, 19.0, 0.0, 0.01, 0.05 * k))
                      for k in range(pose_rows)])
    with open(folder / "global_pose.csv", "w") as f:
        for ns, m in zip(pose_ns, poses):
            f.write(",".join([str(int(ns))] + [f"{v:.10g}" for v in m[:3, :4].reshape(-1)]) + "\n")
    scan_ns = T0_NS + 50_000_000 + 100_000_000 * np.arange(scans)
    scan_ns = np.append(scan_ns, pose_ns[-1] + 50_000_000)  # after the last pose: dropped
    clouds = []
    for ns in scan_ns:
        pts = rng.uniform(-40, 40, (300, 4)).astype(np.float32)
        pts.astype("<f4").tofile(scan_dir / f"{int(ns)}.bin")
        clouds.append(pts)
    return pose_ns * 1e-9, poses, scan_ns * 1e-9, clouds


def test_layout_poses_and_split(tmp_path):
    truth = {}
    for k, name in enumerate(("DCC01", "DCC02", "KAIST01", "KAIST03")):
        truth[name] = write_mulran_sequence(tmp_path, name, nested=k % 2 == 0, seed=k)
    dataset = load_mulran(tmp_path)
    assert dataset.splits.map == ("DCC01", "KAIST01") and dataset.splits.query == ("DCC02", "KAIST03")
    pose_t, poses, scan_t, clouds = truth["DCC02"]
    seq = dataset.sequences["DCC02"]
    assert len(seq) == 4 and seq.metadata["scans_outside_ground_truth"] == 1
    expected = interpolate_poses(scan_t[:4], pose_t, poses) @ xyzrpy_to_matrix(BASE_TO_LIDAR)
    np.testing.assert_allclose(seq.poses, expected, atol=1e-6)
    np.testing.assert_allclose(seq.timestamps, scan_t[:4])
    np.testing.assert_array_equal(seq[2].points, clouds[2])
    assert seq[2].point_times is None
    base = load_mulran(tmp_path, base_to_lidar=[0, 0, 0, 0, 0, 0]).sequences["DCC02"]
    np.testing.assert_allclose(base.poses, interpolate_poses(scan_t[:4], pose_t, poses), atol=1e-6)
    assert dataset.metadata["sensor"] == "Ouster OS1-64" and dataset.metadata["recall_radius_m"] == 25.0


def test_registered_and_options_validated(tmp_path):
    write_mulran_sequence(tmp_path, "Riverside01")
    dataset = open_loader("mulran", DatasetOptions(path=tmp_path))
    assert dataset.splits.map == ("Riverside01",) and dataset.splits.query == ("Riverside01",)
    with pytest.raises(ConfigError, match="unknown keys"):
        open_loader("mulran", DatasetOptions(path=tmp_path, params={"extrinsic": [0] * 6}))


def test_bad_files_name_file_and_line(tmp_path):
    write_mulran_sequence(tmp_path, "Sejong01")
    csv = tmp_path / "Sejong01" / "global_pose.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join(lines[:3] + [lines[3].rsplit(",", 1)[0]] + lines[4:]) + "\n")
    with pytest.raises(DatasetError, match=r"global_pose\.csv, line 4: expected 13 values"):
        load_mulran(tmp_path)
    bent = lines[5].split(",")
    bent[1] = "2.0"  # r11 = 2: not a rotation
    csv.write_text("\n".join(lines[:5] + [",".join(bent)] + lines[6:]) + "\n")
    with pytest.raises(DatasetError, match=r"line 6: rotation is not orthonormal"):
        load_mulran(tmp_path)
    csv.write_text("\n".join(lines[:2] + [lines[5], lines[2]] + lines[6:]) + "\n")
    with pytest.raises(DatasetError, match=r"line 4: pose times are not sorted"):
        load_mulran(tmp_path)
    csv.write_text("\n".join(lines) + "\n")
    scan = sorted((tmp_path / "Sejong01" / "sensor_data" / "Ouster").iterdir())[1]
    scan.write_bytes(scan.read_bytes()[:-3])
    with pytest.raises(DatasetError, match=r"\.bin, frame 1: size .* truncated"):
        load_mulran(tmp_path).sequences["Sejong01"][1]
    with pytest.raises(DatasetError, match="no sequence folders with global_pose.csv"):
        load_mulran(tmp_path / "Sejong01" / "sensor_data")
