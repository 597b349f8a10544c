"""KITTI, Oxford, vReLoc and NCLT loaders against files written in their exact formats, and the
KITTI / vReLoc loaders on the shared real samples (skipped when absent)."""

import numpy as np
import pytest

from locbench.datasets.kitti import load_kitti
from locbench.datasets.nclt import load_nclt
from locbench.datasets.oxford import decode_velodyne_png, load_oxford
from locbench.datasets.vreloc import load_vreloc
from locbench.errors import DatasetError
from locbench.geometry import rotation_to_quaternion
from tests.oracles import NCLT_BODY_TO_VELODYNE_DEG, OXFORD_INS, OXFORD_VELODYNE_LEFT, scipy_xyzrpy

from .dataset_writers import encode_velodyne_png, kitti_lines, pose, random_scan, rot_z


def _angle_deg(r: np.ndarray) -> float:
    return float(np.rad2deg(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))))


# ---------------------------------------------------------------------------------------- KITTI

KITTI_TR = np.array([[0.0, -1.0, 0.0, 0.1], [0.0, 0.0, -1.0, -0.05], [1.0, 0.0, 0.0, -0.3], [0, 0, 0, 1]])


def _write_kitti(root, name="00", n=3, tr=KITTI_TR):
    rng = np.random.default_rng(0)
    velo = root / "sequences" / name / "velodyne"
    velo.mkdir(parents=True)
    for i in range(n):
        random_scan(rng).astype("<f4").tofile(velo / f"{i:06d}.bin")
    (root / "sequences" / name / "times.txt").write_text("".join(f"{0.1 * i:e}\n" for i in range(n)))
    tr_text = " ".join(f"{v:.12e}" for v in tr[:3].ravel())
    (root / "sequences" / name / "calib.txt").write_text(f"P0: {' '.join(['0'] * 12)}\nTr: {tr_text}\n")
    velo_poses = [pose(2.0 * i, 0.3 * i, 0.0, 0.05 * i) for i in range(n)]
    cam_poses = [KITTI_TR @ p @ np.linalg.inv(KITTI_TR) for p in velo_poses]  # T_w_cam0
    (root / "poses").mkdir(exist_ok=True)
    (root / "poses" / f"{name}.txt").write_text(kitti_lines(cam_poses))
    return velo_poses


def test_kitti_converts_cam0_poses_to_lidar(tmp_path):
    velo_poses = _write_kitti(tmp_path)
    ds = load_kitti(tmp_path)
    seq = ds.sequences["00"]
    np.testing.assert_allclose(seq.frame_poses, np.stack(velo_poses), atol=1e-6)
    np.testing.assert_allclose(seq.frame_timestamps, [0.0, 0.1, 0.2])
    assert seq[2].points.shape == (500, 4)
    assert ds.metadata["environment"] == "outdoor" and ds.metadata["recall_radius_m"] == 25.0


def test_kitti_sequence_without_poses_and_errors(tmp_path):
    _write_kitti(tmp_path, "00")
    _write_kitti(tmp_path, "11")
    (tmp_path / "poses" / "11.txt").unlink()
    ds = load_kitti(tmp_path)
    assert ds.sequences["11"].poses is None and ds.splits.map == ("00",) and ds.splits.query == ("11",)
    with pytest.raises(DatasetError, match="unknown sequences"):
        load_kitti(tmp_path, sequences=["05"])
    (tmp_path / "poses" / "00.txt").write_text(kitti_lines([np.eye(4)] * 2))
    with pytest.raises(DatasetError, match=r"00\.txt, line 3: 2 poses for 3 scans"):
        load_kitti(tmp_path)


def test_kitti_missing_tr(tmp_path):
    _write_kitti(tmp_path)
    (tmp_path / "sequences" / "00" / "calib.txt").write_text("P0: 1 2 3\n")
    with pytest.raises(DatasetError, match=r"calib\.txt: no 'Tr:'"):
        load_kitti(tmp_path)


@pytest.mark.shared_data
def test_kitti_shared_poses_agree_with_icp(shared_data):
    import small_gicp

    root = shared_data / "kitti-mini"
    if not root.is_dir():
        pytest.skip("kitti-mini absent")
    seq = load_kitti(root).sequences["00"]
    first, last = seq[0], seq[9]
    gt = first.pose.inverse().matrix @ last.pose.matrix  # T_scan0_scan9
    perturb = pose(0.4, -0.3, 0.1, np.deg2rad(2.0))
    result = small_gicp.align(first.points[:, :3].astype(np.float64), last.points[:, :3].astype(np.float64),
                              gt @ perturb, registration_type="GICP", downsampling_resolution=0.3,
                              max_correspondence_distance=2.0, num_threads=2, max_iterations=50)
    delta = np.linalg.inv(gt) @ result.T_target_source
    assert result.converged
    assert np.linalg.norm(delta[:3, 3]) <= 0.10
    assert _angle_deg(delta[:3, :3]) <= 0.5


# --------------------------------------------------------------------------------------- Oxford

RUN = "2019-01-11-14-02-26"


def _write_oxford(root, *, png=False):
    run = root / RUN
    (run / "velodyne_left").mkdir(parents=True)
    (run / "gps").mkdir()
    rng = np.random.default_rng(0)
    stamps = [1_000_000, 1_050_000, 1_100_000]  # us
    for s in stamps:
        pts = random_scan(rng, 64)
        if png:
            encode_velodyne_png(run / "velodyne_left" / f"{s}.png", np.full((32, 10), 10.0),
                                np.linspace(0, np.pi, 10), np.full((32, 10), 7, np.uint8))
        else:
            np.ascontiguousarray(pts.T).astype("<f4").tofile(run / "velodyne_left" / f"{s}.bin")
    (run / "velodyne_left.timestamps").write_text("".join(f"{s} 1\n" for s in stamps))
    header = ("timestamp,ins_status,latitude,longitude,altitude,northing,easting,down,utm_zone,"
              "velocity_north,velocity_east,velocity_down,roll,pitch,yaw\n")
    rows = [f"{t},INS_SOLUTION_GOOD,51.7,-1.2,100,{n},{e},-100.0,30U,0,0,0,0,0,{yaw}\n"
            for t, n, e, yaw in [(950_000, 10.0, 20.0, 0.0), (1_150_000, 14.0, 20.0, np.pi / 2)]]
    (run / "gps" / "ins.csv").write_text(header + "".join(rows))
    return stamps


def test_oxford_interpolates_ins_and_applies_extrinsics(tmp_path):
    _write_oxford(tmp_path)
    (tmp_path / "extrinsics").mkdir()
    (tmp_path / "extrinsics" / "velodyne_left.txt").write_text("0 0 0 0 0 0\n")
    (tmp_path / "extrinsics" / "ins.txt").write_text("0 0 0 0 0 0\n")
    ds = load_oxford(tmp_path)
    assert ds.splits.map == (RUN,)
    seq = ds.sequences[RUN]
    # t = 1.05 s is halfway between the INS samples at 0.95 s and 1.15 s: lerp + slerp
    np.testing.assert_allclose(seq.frame_poses[1][:3, 3], [12.0, 20.0, -100.0], atol=1e-9)
    np.testing.assert_allclose(seq.frame_poses[1][:3, :3], rot_z(np.pi / 4), atol=1e-9)
    np.testing.assert_allclose(seq.frame_poses[0][:3, 3], [11.0, 20.0, -100.0], atol=1e-9)
    pts = seq[0].points
    assert pts.shape == (64, 4)


def test_oxford_default_extrinsics_and_block_layout(tmp_path):
    _write_oxford(tmp_path)
    ds = load_oxford(tmp_path)
    # The SDK's extrinsics (x y z roll pitch yaw, R = Rz Ry Rx), typed from its documentation and
    # turned into matrices by scipy, not by the loader's own helper.
    t_stereo_velo = scipy_xyzrpy(*OXFORD_VELODYNE_LEFT)
    t_stereo_ins = scipy_xyzrpy(*OXFORD_INS)
    t_ins_velo = np.linalg.inv(t_stereo_ins) @ t_stereo_velo
    t_world_ins = pose(12.0, 20.0, -100.0, np.pi / 4)
    np.testing.assert_allclose(ds.sequences[RUN].frame_poses[1], t_world_ins @ t_ins_velo, atol=1e-9)
    raw = np.fromfile(tmp_path / RUN / "velodyne_left" / "1000000.bin", "<f4").reshape(4, -1)
    np.testing.assert_array_equal(ds.sequences[RUN][0].points, raw.T)


def test_oxford_png_raw_decoding(tmp_path):
    _write_oxford(tmp_path, png=True)
    pts = load_oxford(tmp_path).sequences[RUN][0].points
    assert pts.shape == (320, 4)
    r_xy = np.hypot(pts[:, 0], pts[:, 1])
    from locbench.datasets.oxford import HDL32E_ELEVATIONS

    np.testing.assert_allclose(np.sort(np.unique(np.round(r_xy, 3))),
                               np.sort(np.unique(np.round(np.cos(HDL32E_ELEVATIONS[:, 0]) * 10.0, 3))), atol=2e-3)
    first_column = pts[::10]  # azimuth 0: x = 0, y = -cos(el) r
    np.testing.assert_allclose(first_column[:, 0], 0.0, atol=1e-4)
    assert np.all(first_column[:, 1] < 0) and np.all(pts[:, 3] == 7)


def test_oxford_png_drops_short_ranges(tmp_path):
    ranges = np.full((32, 4), 5.0)
    ranges[:, 0] = 0.5  # below the 1 m minimum
    encode_velodyne_png(tmp_path / "x.png", ranges, np.zeros(4), np.zeros((32, 4), np.uint8))
    assert decode_velodyne_png(tmp_path / "x.png").shape == (96, 4)


def test_oxford_bad_ins_row(tmp_path):
    _write_oxford(tmp_path)
    path = tmp_path / RUN / "gps" / "ins.csv"
    path.write_text(path.read_text() + "1200000,GOOD,1,2\n")
    with pytest.raises(DatasetError, match=r"ins\.csv, line 4: 4 fields"):
        load_oxford(tmp_path)


# --------------------------------------------------------------------------------------- vReLoc


def _write_vreloc(root, seqs=("seq-03", "seq-05", "seq-13")):
    rng = np.random.default_rng(0)
    for s in seqs:
        (root / s).mkdir(parents=True)
        for i in range(2):
            pts = random_scan(rng, 100)
            np.ascontiguousarray(pts.T).astype("<f4").tofile(root / s / f"frame-{i:06d}.bin")
            m = pose(0.1 * i, 0.2, 0.4, 0.3 * i)
            (root / s / f"frame-{i:06d}.pose.txt").write_text(
                "\n".join(",".join(repr(float(v)) for v in row) for row in m) + "\n")


def test_vreloc_paper_split_and_poses(tmp_path):
    _write_vreloc(tmp_path)
    ds = load_vreloc(tmp_path)
    assert ds.splits.map == ("seq-03",) and ds.splits.query == ("seq-05",)
    assert ds.splits.validation == ("seq-13",)
    assert ds.metadata["environment"] == "indoor" and ds.metadata["recall_radius_m"] == pytest.approx(1.0)
    np.testing.assert_allclose(ds.sequences["seq-05"].frame_poses[1], pose(0.1, 0.2, 0.4, 0.3), atol=1e-12)
    assert ds.sequences["seq-05"][1].points.shape == (100, 4)


def test_vreloc_missing_pose_names_frame(tmp_path):
    _write_vreloc(tmp_path, ("seq-03",))
    (tmp_path / "seq-03" / "frame-000001.pose.txt").unlink()
    with pytest.raises(DatasetError, match=r"frame-000001\.bin, frame 1: missing pose file"):
        load_vreloc(tmp_path)


@pytest.mark.shared_data
def test_vreloc_shared_sample(shared_data):
    root = shared_data / "vreloc-sample"
    if not root.is_dir():
        pytest.skip("vreloc-sample absent")
    ds = load_vreloc(root)
    frame = ds.sequences["seq-00"][0]
    assert frame.points.shape == (67755, 4)
    assert frame.pose.problem() is None
    np.testing.assert_allclose(frame.pose.translation, [-0.250351062061, 0.979744512988, 0.429758703296])
    # an indoor scan: the room is a few metres across
    assert np.median(np.linalg.norm(frame.points[:, :3], axis=1)) < 6.0


# ----------------------------------------------------------------------------------------- NCLT


def _write_nclt(root, date="2012-01-22"):
    scans = root / date / "velodyne_sync"
    scans.mkdir(parents=True)
    record = np.dtype([("x", "<u2"), ("y", "<u2"), ("z", "<u2"), ("i", "u1"), ("l", "u1")])
    for u in (1_000_000, 1_100_000):
        r = np.zeros(3, dtype=record)
        r["x"] = [20000, 20200, 19800]  # 0, 1, -1 m
        r["y"], r["z"], r["i"], r["l"] = 20000, 20400, [5, 6, 7], [0, 1, 2]
        r.tofile(scans / f"{u}.bin")
    (root / f"groundtruth_{date}.csv").write_text(
        "900000,nan,nan,nan,nan,nan,nan\n900000,0,0,0,0,0,0\n1200000,3,0,0,0,0,0.3\n")


def test_nclt_records_and_ground_truth(tmp_path):
    _write_nclt(tmp_path)
    ds = load_nclt(tmp_path, body_to_velodyne=(0, 0, 0, 0, 0, 0))
    seq = ds.sequences["2012-01-22"]
    np.testing.assert_allclose(seq[0].points, [[0, 0, 2, 5], [1, 0, 2, 6], [-1, 0, 2, 7]], atol=1e-5)
    np.testing.assert_allclose(seq.frame_poses[0][:3, 3], [1.0, 0, 0], atol=1e-9)  # 1/3 of the way
    np.testing.assert_allclose(rotation_to_quaternion(seq.frame_poses[0][:3, :3]),
                               rotation_to_quaternion(rot_z(0.1)), atol=1e-9)
    with_extrinsic = load_nclt(tmp_path).sequences["2012-01-22"].frame_poses[0]
    assert abs(with_extrinsic[2, 3] - (-0.957)) < 1e-6  # velodyne above the body (z down)
    # the devkit's body-to-velodyne (x y z m, roll pitch yaw deg), typed here, composed by scipy
    x, y, z, *rpy_deg = NCLT_BODY_TO_VELODYNE_DEG
    t_body_velo = scipy_xyzrpy(x, y, z, *np.radians(rpy_deg))
    np.testing.assert_allclose(with_extrinsic, seq.frame_poses[0] @ t_body_velo, atol=1e-9)


def test_nclt_truncated_scan(tmp_path):
    _write_nclt(tmp_path)
    path = tmp_path / "2012-01-22" / "velodyne_sync" / "1100000.bin"
    path.write_bytes(path.read_bytes()[:-1])
    with pytest.raises(DatasetError, match=r"1100000\.bin, frame 1: size 23 bytes"):
        load_nclt(tmp_path).sequences["2012-01-22"][1]


def test_every_loader_is_dispatched_and_an_unknown_one_is_named():
    from locbench.datasets.loaders import open_loader
    from locbench.errors import ConfigError
    from locbench.registry import DatasetOptions

    with pytest.raises(ConfigError, match="loaders: folder, kitti, mulran, nclt, oxford, rosbag, vreloc"):
        open_loader("lidar-x", DatasetOptions())
    with pytest.raises(ConfigError, match=r"unknown keys \['nope'\]"):
        open_loader("nclt", DatasetOptions(params={"nope": 1}))
