"""Property-based tests of every file parser in locbench/datasets/: valid files round trip within
float precision; garbage, appended or truncated bytes give DatasetError naming the file (and the
line, for text formats), never another exception."""

import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from locbench.datasets.common import read_bin_blocks, read_bin_rows, read_times, write_times
from locbench.posefiles import read_pose_file, write_kitti_poses
from locbench.datasets.folder import read_scan_file
from locbench.datasets.kitti import read_calib_tr
from locbench.datasets.nclt import RECORD, read_ground_truth, read_nclt_scan
from locbench.datasets.oxford import decode_velodyne_png, read_ins
from locbench.datasets.vreloc import read_matrix_pose
from locbench.errors import DatasetError
from locbench.results import RunFolder
from locbench.geometry import rotation_to_quaternion, xyzrpy_to_matrix
from locbench.types import Pose, pose_problem

from tests.datasets.dataset_writers import encode_velodyne_png

# tmp_path is function-scoped; each example writes its own file name under it, which is fine.
SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

finite = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)
unit_quaternions = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 1e-2).map(lambda q: np.asarray(q) / np.linalg.norm(q))
translations = st.lists(finite, min_size=3, max_size=3).map(np.asarray)
poses = st.builds(lambda q, t: Pose.from_quaternion(q, t).matrix, unit_quaternions, translations)
pose_lists = st.lists(poses, min_size=1, max_size=6).map(np.stack)
angles = st.floats(-np.pi, np.pi, allow_nan=False)
xyzrpy = st.tuples(finite, finite, finite, angles, angles, angles)

# Lines that no parser of numbers may accept: a non-number token, or a wrong count of numbers.
words = st.sampled_from(["abc", "1.2.3", "--1", "0x1g", "nan", "inf", "-inf", "1e400", "None", "[1]", "?", "\x00"])
garbage_lines = st.one_of(
    st.tuples(st.lists(finite, max_size=6), words, st.lists(finite, max_size=6)).map(
        lambda t: " ".join([*map(repr, t[0]), t[1], *map(repr, t[2])])),
    st.lists(finite, min_size=1, max_size=20).filter(lambda v: len(v) not in (8, 12)).map(
        lambda v: " ".join(map(repr, v))),
)


def write(tmp_path: Path, name: str, data: bytes | str) -> Path:
    path = tmp_path / name
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    return path


def assert_dataset_error_or_ok(fn, path: Path):
    """fn(path) either returns or raises DatasetError that names the file."""
    try:
        fn(path)
    except DatasetError as exc:
        assert str(path) in str(exc), exc


# ------------------------------------------------------------------------ KITTI and TUM pose files

@SETTINGS
@given(pose_lists)
def test_kitti_pose_file_round_trip(tmp_path, matrices):
    path = tmp_path / "poses.txt"
    write_kitti_poses(path, matrices)
    back, stamps, fmt = read_pose_file(path)
    assert fmt == "kitti" and stamps is None
    np.testing.assert_allclose(back, matrices, rtol=1e-8, atol=1e-8)


@SETTINGS
@given(pose_lists, st.lists(st.integers(0, 10**12), min_size=6, max_size=6, unique=True))
def test_runfolder_kitti_and_tum_writers_round_trip_through_the_loader(tmp_path, matrices, stamps):
    """The poses/ files a run writes (KITTI %.9e, TUM %.9f) read back with the loaders' reader."""
    stamps = [t * 1e-6 for t in sorted(stamps)[: len(matrices)]]  # scan stamps strictly increase
    folder = RunFolder(tmp_path / "run")
    folder._write_poses("m", "s", stamps, list(matrices))
    kitti, _, fmt = read_pose_file(folder.poses_path("m", "s", "kitti"))
    assert fmt == "kitti"
    np.testing.assert_allclose(kitti, matrices, rtol=1e-8, atol=1e-8)
    tum, tum_stamps, fmt = read_pose_file(folder.poses_path("m", "s", "tum"))
    assert fmt == "tum"
    np.testing.assert_allclose(tum_stamps, stamps, atol=1e-9)
    np.testing.assert_allclose(tum[:, :3, 3], matrices[:, :3, 3], atol=1e-8)
    np.testing.assert_allclose(tum[:, :3, :3], matrices[:, :3, :3], atol=1e-7)


@SETTINGS
@given(pose_lists, st.lists(st.integers(0, 10**15), min_size=6, max_size=6, unique=True),
       st.sampled_from([" ", "\t", ", "]))
def test_tum_lines_written_by_hand_round_trip(tmp_path, matrices, stamps, sep):
    stamps = [t * 1e-6 for t in sorted(stamps)]  # scan stamps strictly increase (else DatasetError)
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for t, m in zip(stamps, matrices):
        w, x, y, z = rotation_to_quaternion(m[:3, :3])
        lines.append(sep.join(repr(float(v)) for v in (t, *m[:3, 3], x, y, z, w)))
    path = write(tmp_path, "tum.txt", "\n".join(lines) + "\n")
    back, back_stamps, fmt = read_pose_file(path)
    assert fmt == "tum"
    np.testing.assert_allclose(back_stamps, stamps[: len(matrices)])
    np.testing.assert_allclose(back, matrices, atol=1e-9)


@SETTINGS
@given(pose_lists, garbage_lines, st.data())
def test_a_garbage_line_in_a_pose_file_names_file_and_line(tmp_path, matrices, garbage, data):
    assert len(garbage.splitlines()) == 1
    path = tmp_path / "poses.txt"
    write_kitti_poses(path, matrices)
    lines = path.read_text().splitlines()
    k = data.draw(st.integers(0, len(lines)), label="insert at")
    path.write_text("\n".join([*lines[:k], garbage, *lines[k:]]) + "\n")
    with pytest.raises(DatasetError) as info:
        read_pose_file(path)
    assert info.value.line == k + 1 and info.value.path == path
    assert f"{path}, line {k + 1}: " in str(info.value)


@SETTINGS
@given(pose_lists, st.lists(finite, min_size=12, max_size=12), st.data())
def test_a_non_rigid_kitti_row_names_its_line(tmp_path, matrices, row, data):
    m = np.eye(4)
    m[:3] = np.reshape(row, (3, 4))
    assume(pose_problem(m) is not None)
    path = tmp_path / "poses.txt"
    write_kitti_poses(path, matrices)
    lines = path.read_text().splitlines()
    k = data.draw(st.integers(0, len(lines)), label="insert at")
    path.write_text("\n".join([*lines[:k], " ".join(map(repr, row)), *lines[k:]]) + "\n")
    with pytest.raises(DatasetError, match=r"line %d: (rotation|pose)" % (k + 1)):
        read_pose_file(path)


TEXT_PARSERS = (read_pose_file, read_times, read_calib_tr, read_matrix_pose, read_ins, read_ground_truth)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(min_size=1, max_size=200), st.binary(max_size=200))
def test_random_bytes_around_a_word_are_a_dataset_error_in_every_text_parser(tmp_path, before, after):
    """Random bytes with the line "nope" after the first line: no parser may accept that file
    (not text, not a number, a missing header, Tr or row; NCLT's header may only be line 1), and
    each says so with a DatasetError naming the file, never another exception or a silent result."""
    path = write(tmp_path, "f.txt", before + b"\nnope\n" + after)
    for fn in TEXT_PARSERS:
        with pytest.raises(DatasetError) as info:
            fn(path)
        assert info.value.path == path and str(path) in str(info.value)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=300))
def test_random_bytes_are_parsed_or_a_dataset_error(tmp_path, data):
    path = write(tmp_path, "f.txt", data)
    for fn in TEXT_PARSERS:
        assert_dataset_error_or_ok(fn, path)


@pytest.mark.parametrize("data", [b"\xff\xfe\x00garbage", b"\x00\x01\x02", b"nope\n"])
def test_binary_or_wordy_files_are_a_dataset_error_in_every_text_parser(tmp_path, data):
    path = write(tmp_path, "f.txt", data)
    for fn in TEXT_PARSERS:
        with pytest.raises(DatasetError, match=r"f\.txt"):
            fn(path)


@SETTINGS
@given(pose_lists, st.integers(1, 400), st.binary(min_size=1, max_size=40))
def test_truncated_or_appended_pose_file_never_crashes(tmp_path, matrices, cut, tail):
    path = tmp_path / "poses.txt"
    write_kitti_poses(path, matrices)
    good = path.read_bytes()
    for data in (good[: max(0, len(good) - cut)], good + tail, good[:-1] + tail):
        path.write_bytes(data)
        assert_dataset_error_or_ok(read_pose_file, path)


@SETTINGS
@given(st.lists(st.integers(0, 10**15), min_size=1, max_size=20, unique=True))
def test_times_round_trip(tmp_path, stamps):
    stamps = [t * 1e-6 for t in sorted(stamps)]  # write_times keeps microseconds
    path = tmp_path / "times.txt"
    write_times(path, np.asarray(stamps))
    np.testing.assert_allclose(read_times(path), stamps, atol=1e-6)


@SETTINGS
@given(st.lists(st.integers(0, 10**9), min_size=2, max_size=20))
def test_times_that_do_not_increase_name_the_line(tmp_path, stamps):
    path = tmp_path / "times.txt"
    path.write_text("".join(f"{t * 1e-3:.6f}\n" for t in stamps))
    bad = next((i for i in range(1, len(stamps)) if stamps[i] <= stamps[i - 1]), None)
    if bad is None:
        assert len(read_times(path)) == len(stamps)
    else:
        with pytest.raises(DatasetError, match=rf"line {bad + 1}: timestamp .* does not increase"):
            read_times(path)


# ------------------------------------------------------------------------------------ KITTI calib

@SETTINGS
@given(poses, st.sampled_from(["Tr", "Tr_velo_to_cam"]), st.permutations(["P0", "P1", "P2", "P3", "TR"]))
def test_kitti_calib_round_trip(tmp_path, tr, key, others):
    lines = [f"{name}: " + " ".join(["0"] * 12) for name in others]
    lines.insert(2, f"{key}: " + " ".join(repr(float(v)) for v in tr[:3].ravel()))
    path = write(tmp_path, "calib.txt", "\n".join(lines) + "\n")
    np.testing.assert_allclose(read_calib_tr(path), tr)


@SETTINGS
@given(garbage_lines.filter(lambda s: not s.startswith("#")))
def test_kitti_calib_garbage_tr_names_the_line(tmp_path, garbage):
    assume(len(garbage.split()) != 12 or any(w in garbage for w in ("abc", "1.2.3", "--1", "0x1g", "None", "[1]",
                                                                       "?", "nan", "inf", "1e400", "\x00")))
    path = write(tmp_path, "calib.txt", "P0: " + " ".join(["0"] * 12) + f"\nTr: {garbage}\n")
    with pytest.raises(DatasetError, match=r"calib\.txt, line 2: "):
        read_calib_tr(path)


# ------------------------------------------------------------------------ vReLoc 4x4 pose files

@SETTINGS
@given(poses, st.sampled_from([",", " ", "\t"]), st.booleans(), st.booleans())
def test_vreloc_matrix_pose_round_trip(tmp_path, m, sep, one_line, three_rows):
    rows = m[:3] if three_rows else m
    text = (sep.join(repr(float(v)) for v in rows.ravel()) if one_line
            else "\n".join(sep.join(repr(float(v)) for v in row) for row in rows))
    path = write(tmp_path, "frame-000000.pose.txt", text + "\n")
    np.testing.assert_allclose(read_matrix_pose(path), m)


# ----------------------------------------------------------------- Oxford ins.csv, NCLT ground truth

@SETTINGS
@given(st.lists(st.tuples(st.integers(0, 2 ** 52), xyzrpy), min_size=1, max_size=5))
def test_oxford_ins_round_trip(tmp_path, rows):
    header = "timestamp,ins_status,latitude,longitude,altitude,northing,easting,down,utm_zone," \
             "velocity_north,velocity_east,velocity_down,roll,pitch,yaw"
    lines = [header]
    for stamp, (x, y, z, r, p, yaw) in rows:
        lines.append(",".join([str(stamp), "INS_SOLUTION_GOOD", "51.7", "-1.2", "100", repr(x), repr(y),
                               repr(z), "30U", "0", "0", "0", repr(r), repr(p), repr(yaw)]))
    path = write(tmp_path, "ins.csv", "\n".join(lines) + "\n")
    stamps, matrices = read_ins(path)
    np.testing.assert_allclose(stamps, [s * 1e-6 for s, _ in rows])
    np.testing.assert_allclose(matrices, np.stack([xyzrpy_to_matrix(v) for _, v in rows]))


@SETTINGS
@given(st.lists(st.tuples(st.integers(0, 2 ** 52), xyzrpy), min_size=1, max_size=5), st.booleans())
def test_nclt_ground_truth_round_trip(tmp_path, rows, nan_row):
    lines = [",".join([str(stamp), *map(repr, values)]) for stamp, values in rows]
    if nan_row:  # the devkit's files hold rows of NaN: skipped
        lines.insert(0, "0," + ",".join(["nan"] * 6))
    path = write(tmp_path, "groundtruth.csv", "\n".join(lines) + "\n")
    stamps, matrices = read_ground_truth(path)
    np.testing.assert_allclose(stamps, [s * 1e-6 for s, _ in rows])
    np.testing.assert_allclose(matrices, np.stack([xyzrpy_to_matrix(v) for _, v in rows]))


# ------------------------------------------------------------------------------ binary scan files

scans = st.integers(1, 64).flatmap(lambda n: st.lists(
    st.floats(-1e4, 1e4, allow_nan=False, width=32), min_size=4 * n, max_size=4 * n)).map(
    lambda v: np.asarray(v, dtype=np.float32).reshape(-1, 4))


@SETTINGS
@given(scans, st.integers(1, 1024), st.binary(min_size=1, max_size=40))
def test_bin_rows_round_trip_and_bad_sizes(tmp_path, pts, cut, tail):
    path = tmp_path / "000000.bin"
    pts.astype("<f4").tofile(path)
    np.testing.assert_array_equal(read_bin_rows(path, 4, frame=0), pts)
    np.testing.assert_array_equal(read_scan_file(path, frame=0), pts)
    good = path.read_bytes()
    for data in (good[: max(0, len(good) - cut)], good + tail):
        path.write_bytes(data)
        if len(data) and len(data) % 16 == 0:  # whole rows: a prefix or extra rows, not detectable
            assert read_bin_rows(path, 4, frame=0).shape == (len(data) // 16, 4)
        else:
            with pytest.raises(DatasetError, match=r"000000\.bin, frame 0: size %d bytes" % len(data)):
                read_bin_rows(path, 4, frame=0)


@SETTINGS
@given(scans, st.integers(1, 1024), st.binary(min_size=1, max_size=40))
def test_oxford_block_layout_round_trip_and_bad_sizes(tmp_path, pts, cut, tail):
    path = tmp_path / "1547000000000000.bin"
    np.ascontiguousarray(pts.T).astype("<f4").tofile(path)  # all x, all y, all z, all intensity
    np.testing.assert_array_equal(read_bin_blocks(path, frame=3), pts)
    good = path.read_bytes()
    for data in (good[: max(0, len(good) - cut)], good + tail):
        path.write_bytes(data)
        if len(data) and len(data) % 16 == 0:
            assert read_bin_blocks(path, frame=3).shape == (len(data) // 16, 4)
        else:
            with pytest.raises(DatasetError, match=r"\.bin, frame 3: size"):
                read_bin_blocks(path, frame=3)


@SETTINGS
@given(st.lists(st.tuples(st.integers(0, 65535), st.integers(0, 65535), st.integers(0, 65535),
                          st.integers(0, 255), st.integers(0, 255)), min_size=1, max_size=50),
       st.integers(1, 400), st.binary(min_size=1, max_size=20))
def test_nclt_records_round_trip_and_bad_sizes(tmp_path, records, cut, tail):
    raw = np.array(records, dtype=RECORD)
    path = tmp_path / "1326030975726043.bin"
    raw.tofile(path)
    pts = read_nclt_scan(path, frame=2)
    expected = np.column_stack([raw["x"] * 0.005 - 100.0, raw["y"] * 0.005 - 100.0,
                                raw["z"] * 0.005 - 100.0, raw["intensity"]])
    np.testing.assert_allclose(pts, expected, atol=1e-5)
    assert pts.dtype == np.float32
    good = path.read_bytes()
    for data in (good[: max(0, len(good) - cut)], good + tail):
        path.write_bytes(data)
        if len(data) and len(data) % 8 == 0:
            assert read_nclt_scan(path, frame=2).shape == (len(data) // 8, 4)
        else:
            with pytest.raises(DatasetError, match=r"\.bin, frame 2: size"):
                read_nclt_scan(path, frame=2)


@SETTINGS
@given(scans, st.sampled_from([3, 4]), st.integers(1, 2000))
def test_npy_round_trip_and_truncation(tmp_path, pts, columns, cut):
    path = tmp_path / "000000.npy"
    np.save(path, pts[:, :columns])
    np.testing.assert_array_equal(read_scan_file(path, frame=0), pts[:, :columns])
    good = path.read_bytes()
    path.write_bytes(good[: max(1, len(good) - cut)])
    with pytest.raises(DatasetError, match=r"000000\.npy, frame 0: "):
        read_scan_file(path, frame=0)


@pytest.mark.parametrize("content", ["empty", "strings"])
def test_unreadable_npy_is_a_dataset_error(tmp_path, content):
    path = tmp_path / "000000.npy"
    if content == "empty":
        path.write_bytes(b"")
    else:
        np.save(path, np.array([["a", "b", "c"]]))
    with pytest.raises(DatasetError, match=r"000000\.npy, frame 0"):
        read_scan_file(path, frame=0)


# ------------------------------------------------------------------------------ Oxford raw .png

def _png(tmp_path) -> Path:
    path = tmp_path / "1547000000000000.png"
    rng = np.random.default_rng(0)
    encode_velodyne_png(path, rng.uniform(2, 50, (32, 20)), np.linspace(0, 6, 20),
                        rng.integers(0, 255, (32, 20)).astype(np.uint8))
    return path


@SETTINGS
@given(st.integers(1, 2000), st.binary(min_size=1, max_size=40))
def test_truncated_or_appended_png_never_crashes(tmp_path, cut, tail):
    path = _png(tmp_path)
    good = path.read_bytes()
    for data in (good[: max(0, len(good) - cut)], good + tail):
        path.write_bytes(data)
        assert_dataset_error_or_ok(lambda p: decode_velodyne_png(p, frame=0), path)


def test_png_with_a_corrupt_header_is_a_dataset_error(tmp_path):
    path = _png(tmp_path)
    data = bytearray(path.read_bytes())
    data[8:12] = struct.pack(">I", 5)  # IHDR chunk length 13 -> 5
    path.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match=r"\.png, frame 0"):
        decode_velodyne_png(path, frame=0)
