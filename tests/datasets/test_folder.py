"""The plain-folder loader and the errors it raises on malformed files."""

import json
import os

import numpy as np
import pytest

from locbench.datasets.folder import load_folder
from locbench.errors import DatasetError
from .dataset_writers import kitti_lines, pose, random_scan, write_folder_sequence


@pytest.mark.parametrize("ext", [".bin", ".npy", ".pcd", ".ply"])
def test_reads_every_scan_format(tmp_path, ext):
    rng = np.random.default_rng(0)
    scans = [random_scan(rng, 300 + i) for i in range(3)]
    poses = [pose(i, 2 * i, 0.5, 0.1 * i) for i in range(3)]
    write_folder_sequence(tmp_path / "a", scans, poses, [0.0, 0.1, 0.25], ext=ext)
    ds = load_folder(tmp_path)
    seq = ds.sequences["a"]
    assert len(seq) == 3
    np.testing.assert_allclose(seq.frame_timestamps, [0.0, 0.1, 0.25])
    np.testing.assert_allclose(seq.frame_poses[2], poses[2], atol=1e-8)
    frame = seq[1]
    np.testing.assert_allclose(frame.points[:, :3], scans[1][:, :3], atol=1e-5)
    if ext != ".ply":  # open3d's PLY writer keeps no custom intensity attribute
        np.testing.assert_allclose(frame.points[:, 3], scans[1][:, 3], atol=1e-5)


def test_tum_poses_and_default_splits(tmp_path):
    rng = np.random.default_rng(1)
    for name in ("s1", "s2", "s3"):
        write_folder_sequence(tmp_path / name, [random_scan(rng) for _ in range(2)])
    # TUM: t tx ty tz qx qy qz qw; a 90 deg yaw about z
    q = np.sin(np.pi / 4)
    (tmp_path / "s3" / "poses.txt").write_text(
        "# timestamp tx ty tz qx qy qz qw\n"
        f"10.0 1 2 3 0 0 0 1\n10.5 4 5 6 0 0 {q} {np.cos(np.pi / 4)}\n")
    ds = load_folder(tmp_path)
    assert ds.splits.map == ("s1", "s2") and ds.splits.query == ("s3",)
    seq = ds.sequences["s3"]
    np.testing.assert_allclose(seq.frame_timestamps, [10.0, 10.5])
    np.testing.assert_allclose(seq.frame_poses[1][:3, :3], pose(yaw=np.pi / 2)[:3, :3], atol=1e-9)
    assert ds.sequences["s1"].poses is None
    np.testing.assert_allclose(ds.sequences["s1"].frame_timestamps, [0.0, 0.1])
    assert ds.metadata["recall_radius_m"] == 25.0 and ds.sequences["s1"].environment == "outdoor"


def test_manifest_sets_splits_and_indoor_radii(tmp_path):
    rng = np.random.default_rng(2)
    for name in ("a", "b", "c"):
        write_folder_sequence(tmp_path / name, [random_scan(rng)], [pose()])
    (tmp_path / "dataset.json").write_text(json.dumps({
        "name": "mine", "splits": {"map": ["b"], "validation": ["a"], "query": ["c"]},
        "metadata": {"environment": "indoor"}}))
    ds = load_folder(tmp_path)
    assert ds.name == "mine" and ds.splits.map == ("b",) and ds.splits.validation == ("a",)
    assert ds.metadata["recall_radius_m"] == pytest.approx(1.0)
    assert ds.sequences["a"].metadata["environment"] == "indoor"


def test_frames_are_read_lazily(tmp_path):
    rng = np.random.default_rng(3)
    write_folder_sequence(tmp_path / "a", [random_scan(rng) for _ in range(3)], [pose()] * 3)
    ds = load_folder(tmp_path)
    (tmp_path / "a" / "000002.bin").write_bytes(b"\0" * 10)  # corrupt after opening
    ds.sequences["a"][0]
    with pytest.raises(DatasetError, match=r"000002\.bin.*frame 2.*multiple of 16"):
        ds.sequences["a"][2]


def _write_one(tmp_path, pose_text):
    rng = np.random.default_rng(4)
    write_folder_sequence(tmp_path / "a", [random_scan(rng) for _ in range(2)])
    (tmp_path / "a" / "poses.txt").write_text(pose_text)


def test_non_orthonormal_rotation_names_file_and_line(tmp_path):
    bad = pose()
    bad[0, 0] = 1.2
    _write_one(tmp_path, kitti_lines([pose(), bad]))
    with pytest.raises(DatasetError, match=r"poses\.txt, line 2: rotation is not orthonormal"):
        load_folder(tmp_path)


def test_non_finite_pose_value(tmp_path):
    _write_one(tmp_path, kitti_lines([pose()]) + kitti_lines([pose()]).replace("0.000000000e+00", "nan", 1))
    with pytest.raises(DatasetError, match=r"line 2: non-finite"):
        load_folder(tmp_path)


def test_pose_count_must_match_scans(tmp_path):
    _write_one(tmp_path, kitti_lines([pose()]))
    with pytest.raises(DatasetError, match=r"poses\.txt, line 2: 1 poses for 2 scans"):
        load_folder(tmp_path)


def test_wrong_number_of_values(tmp_path):
    _write_one(tmp_path, kitti_lines([pose()]) + "1 2 3\n")
    with pytest.raises(DatasetError, match=r"line 2: expected 12 numbers"):
        load_folder(tmp_path)


def test_times_count_must_match(tmp_path):
    rng = np.random.default_rng(5)
    write_folder_sequence(tmp_path / "a", [random_scan(rng) for _ in range(2)], times=[0.0])
    with pytest.raises(DatasetError, match=r"times\.txt.*1 timestamps for 2 scans"):
        load_folder(tmp_path)


def test_truncated_bin_names_frame(tmp_path):
    rng = np.random.default_rng(6)
    write_folder_sequence(tmp_path / "a", [random_scan(rng) for _ in range(2)])
    path = tmp_path / "a" / "000001.bin"
    path.write_bytes(path.read_bytes()[:-3])
    with pytest.raises(DatasetError, match=r"000001\.bin, frame 1: size .* truncated"):
        load_folder(tmp_path).sequences["a"][1]


def test_symlink_out_of_root_is_refused(tmp_path):
    rng = np.random.default_rng(7)
    outside = tmp_path / "outside"
    write_folder_sequence(outside, [random_scan(rng)])
    root = tmp_path / "root"
    (root / "a").mkdir(parents=True)
    os.symlink(outside / "000000.bin", root / "a" / "000000.bin")
    with pytest.raises(DatasetError, match="outside the dataset root"):
        load_folder(root)


def test_missing_folder_and_empty_folder(tmp_path):
    with pytest.raises(DatasetError, match="does not exist"):
        load_folder(tmp_path / "nope")
    with pytest.raises(DatasetError, match="no sequence folders"):
        load_folder(tmp_path)


def test_root_with_scans_is_one_sequence(tmp_path):
    rng = np.random.default_rng(8)
    write_folder_sequence(tmp_path / "run", [random_scan(rng) for _ in range(2)], [pose(), pose(1)])
    ds = load_folder(tmp_path / "run")
    assert list(ds.sequences) == ["run"] and ds.splits.map == ds.splits.query == ("run",)
