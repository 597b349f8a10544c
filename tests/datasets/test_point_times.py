"""Per-point time through the platform: Sequence/Frame/PointCloud, the folder layout, the
rolling-shutter simulator, `datasets convert`, and the deskewing helpers."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from locbench.datasets.cli import app
from locbench.datasets.common import xyzrpy_to_matrix
from locbench.datasets.folder import load_folder, read_scan_with_times, write_folder_dataset, write_scan_file
from locbench.deskew import deskew_points, interpolate_motion, neighbour_motion
from locbench.errors import DatasetError, InvalidInputError
from locbench.types import Sequence

runner = CliRunner()


def test_sequence_carries_point_times_and_validates_them():
    pts = np.ones((5, 4), np.float32)
    seq = Sequence("s", None, np.arange(3) * 0.1, lambda j: (pts, np.linspace(0, 0.1, 5)) if j < 2 else (pts, np.zeros(4)))
    frame = seq[0]
    assert frame.point_times.dtype == np.float64 and frame.cloud.point_times is frame.point_times
    assert Sequence("p", None, np.zeros(1), lambda j: pts)[0].point_times is None
    with pytest.raises(InvalidInputError, match=r"frame 2\): per-point times must be 5 numbers"):
        seq[2]
    bad = Sequence("n", None, np.zeros(1), lambda j: (pts, np.array([0, 1, np.nan, 0, 0.0])))
    with pytest.raises(InvalidInputError, match="1 per-point times are NaN"):
        bad[0]


def test_scan_files_with_times(tmp_path):
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(50, 4)).astype(np.float32)
    times = np.linspace(0, 0.1, 50)
    assert write_scan_file(tmp_path / "a", pts).suffix == ".bin"
    path = write_scan_file(tmp_path / "b", pts, times)
    assert path.suffix == ".npy"
    points, read_times = read_scan_with_times(path)
    np.testing.assert_array_equal(points, pts)
    np.testing.assert_array_equal(read_times, times)
    xyz_only, none = read_scan_with_times(write_scan_file(tmp_path / "c", pts[:, :3]))
    assert xyz_only.shape == (50, 3) and none is None
    records = np.zeros(3, dtype=[("x", "<f4"), ("y", "<f4"), ("t", "<u4")])
    np.save(tmp_path / "d.npy", records)
    with pytest.raises(DatasetError, match=r"d\.npy.*needs 1-D records with fields x, y, z"):
        read_scan_with_times(tmp_path / "d.npy")
    ns = np.zeros(3, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("t", "<u4")])
    ns["x"], ns["t"] = 1.0, [0, 50_000_000, 99_000_000]  # Ouster-style uint32 nanoseconds
    np.save(tmp_path / "e.npy", ns)
    np.testing.assert_allclose(read_scan_with_times(tmp_path / "e.npy")[1], [0.0, 0.05, 0.099])


def test_pcd_time_field(tmp_path):
    o3d = pytest.importorskip("open3d")
    cloud = o3d.t.geometry.PointCloud()
    xyz = np.random.default_rng(1).normal(size=(20, 3)).astype(np.float32)
    cloud.point.positions = o3d.core.Tensor(xyz)
    cloud.point["intensity"] = o3d.core.Tensor(np.full((20, 1), 0.5, np.float32))
    cloud.point["time"] = o3d.core.Tensor(np.linspace(0, 0.1, 20, dtype=np.float32).reshape(-1, 1))
    o3d.t.io.write_point_cloud(str(tmp_path / "000000.pcd"), cloud)
    points, times = read_scan_with_times(tmp_path / "000000.pcd")
    np.testing.assert_allclose(points[:, :3], xyz)
    np.testing.assert_allclose(times, np.linspace(0, 0.1, 20), atol=1e-7)


def test_interpolate_motion_is_slerp_and_lerp():
    delta = xyzrpy_to_matrix((2.0, 0.5, 0.1, 0.02, -0.01, 0.3))
    np.testing.assert_allclose(interpolate_motion(delta, 1.0), delta, atol=1e-12)
    np.testing.assert_allclose(interpolate_motion(delta, 0.0), np.eye(4), atol=1e-12)
    half = interpolate_motion(delta, 0.5)
    np.testing.assert_allclose(half[:3, :3] @ half[:3, :3], delta[:3, :3], atol=1e-12)  # slerp
    np.testing.assert_allclose(half[:3, 3], delta[:3, 3] / 2)  # lerp (decoupled, not a screw motion)
    assert interpolate_motion(delta, np.array([0.0, 0.5, 2.0])).shape == (3, 4, 4)


def test_deskew_points_undoes_a_constant_motion_sweep():
    rng = np.random.default_rng(3)
    world = rng.uniform(-20, 20, (500, 3))
    velocity = xyzrpy_to_matrix((1.8, 0.1, 0.0, 0.0, 0.0, 0.05))  # one 0.1 s frame at 18 m/s, turning
    times = rng.uniform(0, 0.1, 500)
    poses = interpolate_motion(velocity, times / 0.1)  # sensor at each point's time, stamp pose = I
    measured = np.einsum("nji,nj->ni", poses[:, :3, :3], world - poses[:, :3, 3])  # R^T (p - t)
    deskewed = deskew_points(measured, times, velocity, 0.1)
    assert np.abs(measured - world).max() > 1.0
    assert np.abs(deskewed - world).max() < 2e-3  # 1024 time slots over the sweep
    poses_traj = np.stack([np.eye(4), velocity, velocity @ velocity])
    delta, interval = neighbour_motion(poses_traj, np.array([0.0, 0.1, 0.2]), 2)
    np.testing.assert_allclose(delta, velocity, atol=1e-12)
    assert interval == pytest.approx(0.1)


def test_rolling_shutter_sweep_equals_scan_when_not_moving():
    """simulate_sweep with every column at the same pose is simulate_scan, bit for bit."""
    from locbench.sim.lidar import LidarModel, MeshScene, ScanEffects, simulate_scan, simulate_sweep

    vertices = np.array([[10, -50, -5], [10, 50, -5], [10, 0, 40], [-30, -40, -3], [40, -40, -3], [0, 40, -3]], float)
    scene = MeshScene({"wall": (vertices, np.array([[0, 1, 2], [3, 4, 5]]))}, {"wall": 0.7})
    lidar = LidarModel(azimuth_steps=180)
    pose = xyzrpy_to_matrix((0.5, -0.2, 1.0, 0.01, 0.02, 0.3))
    a = simulate_scan(pose, lidar, lidar.directions(), [scene], ScanEffects(), np.random.default_rng(5))
    column_times = np.arange(180) / 180 * 0.1
    b, times = simulate_sweep(np.repeat(pose[None], 180, axis=0), column_times, lidar, lidar.directions(), [scene],
                              ScanEffects(), np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    assert times.shape == (len(b),) and 0 <= times.min() and times.max() < 0.1


def test_rolling_shutter_sweep_deskews_onto_the_surfaces():
    """A sensor driving at 20 m/s towards a wall (plane x = 12 m) over a floor (z = -1.5 m): the raw
    sweep is off the wall by up to 2 m; deskewed with the trajectory's own motion it lies on it."""
    from locbench.sim.lidar import LidarModel, MeshScene, ScanEffects, simulate_sweep
    from locbench.sim.render import sweep_poses

    wall = np.array([[12, -60, -10], [12, 60, -10], [12, 0, 60]], float)
    floor = np.array([[-60, -60, -1.5], [60, -60, -1.5], [0, 60, -1.5]], float)
    scene = MeshScene({"wall": (wall, np.array([[0, 1, 2]])), "floor": (floor, np.array([[0, 1, 2]]))},
                      {"wall": 0.5, "floor": 0.3})
    lidar = LidarModel(azimuth_steps=360, max_range_m=60.0)
    poses = np.stack([xyzrpy_to_matrix((2.0 * k, 0, 0, 0, 0, 0.02 * k)) for k in range(2)])
    times = np.array([0.0, 0.1])
    column_times = np.arange(360) / 360 * 0.1
    columns = sweep_poses(poses, times, 0, column_times)
    points, point_times = simulate_sweep(columns, column_times, lidar, lidar.directions(), [scene],
                                         ScanEffects(range_noise_m=0.0, dropout=0.0), np.random.default_rng(0))
    delta, interval = neighbour_motion(poses, times, 0)
    deskewed = deskew_points(points[:, :3], point_times, delta, interval)
    raw_world = points[:, :3] @ poses[0][:3, :3].T + poses[0][:3, 3]
    fixed_world = deskewed @ poses[0][:3, :3].T + poses[0][:3, 3]
    to_wall, to_floor = np.abs(fixed_world[:, 0] - 12), np.abs(fixed_world[:, 2] + 1.5)
    on_wall = to_wall < to_floor
    assert on_wall.sum() > 100 and (~on_wall).sum() > 100
    assert np.minimum(to_wall, to_floor).max() < 0.01
    assert np.abs(raw_world[on_wall & (fixed_world[:, 2] > 0), 0] - 12).max() > 1.5


def test_rolling_shutter_town_has_point_times(tmp_path):
    from locbench.sim.worlds import open_world

    params = {"traversals": 2, "route_length_m": 20.0, "azimuth_steps": 200, "keep_every": 1, "min_spacing_m": 0.0}
    static = open_world("synthetic-town", size="quick", params=params, cache_dir=tmp_path)
    moving = open_world("synthetic-town", size="quick", params={**params, "rolling_shutter": True}, cache_dir=tmp_path)
    assert moving.metadata["sweep_period_s"] == pytest.approx(0.1) and "rolling_shutter" not in static.metadata
    frame = moving.sequences["full1"][2]
    assert static.sequences["full1"][2].point_times is None
    assert frame.point_times.min() >= 0 and frame.point_times.max() == pytest.approx(0.1 * 199 / 200)
    assert moving.sequences["full1"].sources[0].endswith("000000.npy")
    np.testing.assert_array_equal(moving.sequences["full1"].poses, static.sequences["full1"].poses)
    room = open_world("synthetic-room", size="quick", cache_dir=tmp_path,
                      params={"sequences": 1, "frames_per_sequence": 3, "azimuth_steps": 200, "rolling_shutter": True})
    times = room.sequences["seq-01"][1].point_times
    assert times.min() >= 0 and times.max() == pytest.approx(0.1 * 199 / 200)


def test_default_world_parameters_keep_their_cache_keys():
    """Adding rolling_shutter (default False) must not change the key of any cached world."""
    from locbench.sim.worlds import key_params, world_params

    for world in ("synthetic-town", "synthetic-room"):
        model = world_params(world, "quick")
        assert "rolling_shutter" not in key_params(model)
        assert key_params(world_params(world, "quick", {"rolling_shutter": True}))["rolling_shutter"] is True


def test_convert_writes_a_folder_dataset_that_reads_back(tmp_path):
    rng = np.random.default_rng(2)
    clouds = [rng.normal(size=(40, 4)).astype(np.float32) for _ in range(4)]
    times = [np.linspace(0, 0.1, 40) for _ in range(4)]
    poses = np.stack([xyzrpy_to_matrix((k, 0, 0, 0, 0, 0.1 * k)) for k in range(4)])
    from locbench.types import Dataset, Splits

    outdoor = {"environment": "outdoor"}
    seqs = {"a": Sequence("a", poses, np.arange(4) * 0.1 + 5, lambda j: (clouds[j], times[j]), dict(outdoor)),
            "b": Sequence("b", poses, np.arange(4) * 0.1, lambda j: clouds[j], dict(outdoor))}
    dataset = Dataset("mine", seqs, Splits(("a",), (), ("b",)), {"environment": "outdoor", "sensor": "x"})
    written = write_folder_dataset(dataset, tmp_path / "out")
    assert written == {"a": 4, "b": 4}
    back = load_folder(tmp_path / "out")
    assert back.name == "mine" and back.splits == dataset.splits
    np.testing.assert_allclose(back.sequences["a"].poses, poses, atol=1e-8)
    np.testing.assert_allclose(back.sequences["a"].timestamps, seqs["a"].timestamps, atol=1e-6)
    np.testing.assert_array_equal(back.sequences["a"][2].points, clouds[2])
    np.testing.assert_array_equal(back.sequences["a"][2].point_times, times[2])
    assert back.sequences["b"][0].point_times is None
    with pytest.raises(DatasetError, match="not empty"):
        write_folder_dataset(dataset, tmp_path / "out")


def test_convert_and_info_cli_on_a_bag(tmp_path):
    from locbench.datasets.rosbag_writer import write_rosbag

    from .test_rosbag import make_sequence

    bag = write_rosbag(tmp_path / "drive.bag", make_sequence(), storage="ros1", point_time="uint32_ns")
    info = runner.invoke(app, ["info", f"rosbag:{bag}"])
    assert info.exit_code == 0, info.output
    assert "/points" in info.output and "sensor_msgs/msg/PointCloud2" in info.output and "10.0" in info.output
    as_json = runner.invoke(app, ["info", f"rosbag:{bag}", "--json"])
    summary = json.loads(as_json.output)
    assert summary["bags"]["drive"]["topics"]["/odom"]["messages"] == 6
    assert summary["sequences"]["drive"]["scans_dropped"] == 0
    result = runner.invoke(app, ["convert", f"rosbag:{bag}", str(tmp_path / "folder"), "--no-progress"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert report["frames"] == 6 and report["open_as"] == f"folder:{tmp_path / 'folder'}"
    original = make_sequence()
    back = load_folder(tmp_path / "folder").sequences["drive"]
    np.testing.assert_array_equal(back[4].points, original[4].points)
    np.testing.assert_allclose(back[4].point_times, original[4].point_times, atol=1e-9)
    np.testing.assert_allclose(back.poses, original.poses, atol=1e-8)
    tf_bag = write_rosbag(tmp_path / "tf.bag", make_sequence(), storage="ros1", poses="tf")
    assert runner.invoke(app, ["info", f"rosbag:{tf_bag}"]).exit_code != 0  # no pose topic
    with_option = runner.invoke(app, ["info", f"rosbag:{tf_bag}", "--json", "-o", "tf_frames=[world, sensor]"])
    assert with_option.exit_code == 0, with_option.output
    assert json.loads(with_option.output)["bags"]["tf"]["pose_source"] == "/tf world -> sensor"
