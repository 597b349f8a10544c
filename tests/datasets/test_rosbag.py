"""The rosbag loader on real bags written with rosbags' writers (ROS 1, ROS 2 sqlite3 and mcap)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from locbench.datasets.common import xyzrpy_to_matrix
from locbench.datasets.loaders import open_loader
from locbench.datasets.pointcloud2 import decode_point_cloud2, seconds_from_time_field
from locbench.datasets.rosbag import load_rosbag
from locbench.datasets.rosbag_writer import _store, odometry, open_writer, point_cloud2, write_rosbag
from locbench.errors import ConfigError, DatasetError
from locbench.registry import DatasetOptions
from locbench.types import Sequence

FRAMES = 6
STAMP0 = 1_700_000_000.0  # absolute unix seconds, as real bags have


def make_sequence(seed: int = 0, frames: int = FRAMES, points: int = 800, stamp0: float = STAMP0) -> Sequence:
    rng = np.random.default_rng(seed)
    poses = np.stack([xyzrpy_to_matrix((1.5 * k, 0.2 * k, 0.01 * k, 0.01, -0.02 * k, 0.1 * k)) for k in range(frames)])
    clouds = [rng.uniform(-30, 30, (points, 4)).astype(np.float32) for _ in range(frames)]
    times = [np.sort(rng.uniform(0, 0.1, points)) for _ in range(frames)]
    return Sequence("src", poses, stamp0 + 0.1 * np.arange(frames), lambda j: (clouds[j], times[j]))


def bag_path(tmp_path, storage: str, name: str = "run"):
    return tmp_path / (f"{name}.bag" if storage == "ros1" else name)


@pytest.mark.parametrize("storage", ["ros1", "sqlite3", "mcap"])
@pytest.mark.parametrize("point_time", ["none", "uint32_ns", "float32_s", "float64_abs_s"])
@pytest.mark.parametrize("poses", ["odometry", "tf"])
def test_round_trip(tmp_path, storage, point_time, poses):
    source = make_sequence()
    path = write_rosbag(bag_path(tmp_path, storage), source, storage=storage, point_time=point_time, poses=poses,
                        with_ring=True)
    dataset = load_rosbag(path, tf_frames=["world", "sensor"] if poses == "tf" else None)
    seq = dataset.sequences["run"]
    assert len(seq) == FRAMES and dataset.splits.map == ("run",) and dataset.splits.query == ("run",)
    np.testing.assert_allclose(seq.timestamps, source.timestamps, atol=1e-6, rtol=0)  # float64 ULP at 1.7e9 s: 0.24 us
    np.testing.assert_allclose(seq.poses, source.poses, atol=1e-9, rtol=0)
    for j in (0, FRAMES - 1):
        frame, expected = seq[j], source[j]
        np.testing.assert_array_equal(frame.points, expected.points)
        if point_time == "none":
            assert frame.point_times is None
        else:  # uint32 ns rounds to 1 ns, float32 s to ~4 ns, absolute float64 s to ~0.2 us at 1.7e9 s
            tolerance = {"uint32_ns": 1e-9, "float32_s": 1e-8, "float64_abs_s": 1e-6}[point_time]
            np.testing.assert_allclose(frame.point_times, expected.point_times, atol=tolerance, rtol=0)
            assert frame.cloud.point_times is frame.point_times
    bag = dataset.metadata["bags"]["run"]
    assert bag["storage"] == {"ros1": "ros1", "sqlite3": "ros2-sqlite3", "mcap": "ros2-mcap"}[storage]
    assert bag["topics"]["/points"]["messages"] == FRAMES and bag["topics"]["/points"]["rate_hz"] == pytest.approx(10.0)
    assert seq.metadata["scans_outside_poses"] == 0


@pytest.mark.parametrize("storage", ["ros1", "mcap"])
def test_frames_in_any_order(tmp_path, storage):
    """In-order reads stream through the topic; backward and long forward jumps seek."""
    from locbench.datasets.rosbag import BagScans

    source = make_sequence(frames=40, points=50)
    path = write_rosbag(bag_path(tmp_path, storage), source, storage=storage)
    seq = load_rosbag(path).sequences["run"]
    order = [0, 1, 2, 39, 3, 38, 4, 0, 5] + list(range(6, 40, 7)) + [BagScans.SKIP_LIMIT + 5, 2]
    for j in order:
        np.testing.assert_array_equal(seq[j].points, source[j].points)


def test_several_bags_split_by_name_and_registry_path(tmp_path):
    for k, name in enumerate(("mapping", "run2", "run3")):
        write_rosbag(tmp_path / f"{name}.bag", make_sequence(seed=k), storage="ros1")
    options = DatasetOptions(path=tmp_path / "mapping.bag,run2.bag,run3.bag")  # later names beside the first
    dataset = open_loader("rosbag", options)
    assert list(dataset.sequences) == ["mapping", "run2", "run3"]
    assert dataset.splits.map == ("mapping",) and dataset.splits.query == ("run2", "run3")
    from locbench.datasets.splits import apply_split_overrides

    swapped = apply_split_overrides(dataset, map=["run3"], query=["mapping"])
    assert swapped.splits.map == ("run3",) and swapped.splits.query == ("mapping",)


def test_time_windows_and_dropped_scans(tmp_path):
    source = make_sequence(frames=10)
    # poses only for frames 2..9: scans 0 and 1 have no pose and are dropped
    path = write_rosbag(tmp_path / "w.bag", source, storage="ros1", poses="none")
    tum = write_tum(tmp_path, source.subset(np.arange(2, 10)))
    dataset = load_rosbag(path, poses_file=tum.name, windows={"early": (0.0, 0.45), "late": (0.45, 2.0)})
    early, late = dataset.sequences["early"], dataset.sequences["late"]
    assert len(early) == 3 and len(late) == 5  # frames 2-4 and 5-9
    assert early.metadata["scans_outside_poses"] == 2 and late.metadata["scans_outside_poses"] == 0
    np.testing.assert_allclose(late.poses, source.poses[5:], atol=1e-9)
    assert dataset.splits.map == ("early",) and dataset.splits.query == ("late",)


def test_kitti_poses_file_with_times(tmp_path):
    from locbench.datasets.common import write_times
    from locbench.posefiles import write_kitti_poses

    source = make_sequence()
    path = write_rosbag(tmp_path / "k.bag", source, storage="ros1", poses="none")
    write_kitti_poses(tmp_path / "poses.txt", source.poses)
    write_times(tmp_path / "times.txt", source.timestamps)
    seq = load_rosbag(path, poses_file="poses.txt", poses_times_file="times.txt").sequences["k"]
    np.testing.assert_allclose(seq.poses, source.poses, atol=1e-6)
    with pytest.raises(DatasetError, match="a KITTI poses_file needs poses_times_file"):
        load_rosbag(path, poses_file="poses.txt")
    write_times(tmp_path / "times.txt", source.timestamps[:-1])
    with pytest.raises(DatasetError, match=r"times\.txt, line 6: 5 times for 6 poses"):
        load_rosbag(path, poses_file="poses.txt", poses_times_file="times.txt")
    with pytest.raises(DatasetError, match=r"nope\.txt: file named in dataset_options does not exist"):
        load_rosbag(path, poses_file="nope.txt")


def test_extrinsic_and_time_offset(tmp_path):
    source = make_sequence()
    path = write_rosbag(tmp_path / "x.bag", source, storage="ros1")
    extrinsic = [0.5, -0.1, 1.2, 0.0, 0.0, np.pi / 2]
    dataset = load_rosbag(path, body_to_sensor=extrinsic, time_offset_s=0.05)
    seq = dataset.sequences["x"]
    assert len(seq) == FRAMES - 1  # the last scan + 0.05 s is past the last pose
    from locbench.datasets.common import interpolate_poses

    expected = interpolate_poses(source.timestamps[:-1] + 0.05, source.timestamps, source.poses)
    expected = expected @ xyzrpy_to_matrix(extrinsic)
    np.testing.assert_allclose(seq.poses, expected, atol=1e-9)
    with pytest.raises(DatasetError, match="body_to_sensor: expected 6 numbers"):
        load_rosbag(path, body_to_sensor=[1.0, 2.0])


def test_tf_chain_through_an_intermediate_frame(tmp_path):
    from rosbags.rosbag1 import Writer

    from locbench.datasets.rosbag_writer import tf_message

    source = make_sequence()
    store = _store("ros1")
    t_odom_base = xyzrpy_to_matrix((2.0, -1.0, 0.0, 0.0, 0.0, 0.3))
    path = tmp_path / "tf.bag"
    with Writer(path) as writer:
        points = writer.add_connection("/points", "sensor_msgs/msg/PointCloud2", typestore=store)
        tf = writer.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=store)
        for j in range(FRAMES):
            frame = source[j]
            ns = int(round(frame.timestamp * 1e9))
            writer.write(points, ns, store.serialize_ros1(point_cloud2(store, frame.points, frame.timestamp, "lidar",
                                                                       None, "none"), "sensor_msgs/msg/PointCloud2"))
            t_map_odom = frame.pose.matrix @ np.linalg.inv(t_odom_base)
            msg = tf_message(store, [("map", "odom", t_map_odom), ("odom", "base", t_odom_base)], frame.timestamp)
            writer.write(tf, ns, store.serialize_ros1(msg, "tf2_msgs/msg/TFMessage"))
    seq = load_rosbag(path, tf_frames=["map", "base"]).sequences["tf"]
    np.testing.assert_allclose(seq.poses, source.poses, atol=1e-9)
    with pytest.raises(DatasetError, match=r"no chain of transforms from 'map' to 'lidar'.*frames: base, map, odom"):
        load_rosbag(path, tf_frames=["map", "lidar"])


# -- errors ---------------------------------------------------------------------------------

def test_unknown_option_is_rejected(tmp_path):
    path = write_rosbag(tmp_path / "a.bag", make_sequence(), storage="ros1")
    with pytest.raises(ConfigError, match="unknown keys.*pose_topik"):
        open_loader("rosbag", DatasetOptions(path=path, params={"pose_topik": "/odom"}))
    with pytest.raises(ConfigError, match="stamp"):
        load_rosbag(path, stamp="sometimes")


def test_wrong_topic_lists_the_topics_with_counts(tmp_path):
    path = write_rosbag(tmp_path / "a.bag", make_sequence(), storage="ros1")
    with pytest.raises(DatasetError, match=r"a\.bag: no topic '/velodyne_points' \(scans\); topics: "
                                           r"/odom \(nav_msgs/msg/Odometry, 6 messages\); /points"):
        load_rosbag(path, points_topic="/velodyne_points")
    with pytest.raises(DatasetError, match=r"topic /odom is nav_msgs/msg/Odometry, not sensor_msgs/msg/PointCloud2"):
        load_rosbag(path, points_topic="/odom")


def test_several_cloud_topics_need_a_choice(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = _store("mcap")
    source = make_sequence()
    path = tmp_path / "two"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = [writer.add_connection(t, "sensor_msgs/msg/PointCloud2", typestore=store) for t in ("/front", "/rear")]
        odom = writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=store)
        for j in range(FRAMES):
            frame = source[j]
            ns = int(round(frame.timestamp * 1e9))
            for conn in conns[: 1 + (j % 2)]:
                msg = point_cloud2(store, frame.points, frame.timestamp, "lidar", None, "none")
                writer.write(conn, ns, store.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2"))
            writer.write(odom, ns, store.serialize_cdr(odometry(store, frame.pose.matrix, frame.timestamp),
                                                       "nav_msgs/msg/Odometry"))
    with pytest.raises(DatasetError, match=r"2 sensor_msgs/msg/PointCloud2 topics \(scans\); choose one with "
                                           r"dataset_options points_topic: /front \(.*6 messages\); "
                                           r"/rear \(.*3 messages\)"):
        load_rosbag(path)
    assert len(load_rosbag(path, points_topic="/rear").sequences["two"]) == 3


def test_no_poses_is_an_error_naming_the_bag(tmp_path):
    path = write_rosbag(tmp_path / "bare.bag", make_sequence(), storage="ros1", poses="none")
    with pytest.raises(DatasetError, match=r"bare\.bag: no poses: the bag has no Odometry or PoseStamped topic.*"
                                           r"/points \(sensor_msgs/msg/PointCloud2, 6 messages\)"):
        load_rosbag(path)
    with pytest.raises(DatasetError, match=r"no /tf or /tf_static messages"):
        load_rosbag(path, tf_frames=["world", "sensor"])


@pytest.mark.parametrize("storage", ["ros1", "sqlite3", "mcap"])
def test_unsorted_scan_stamps_name_topic_and_message(tmp_path, storage):
    source = make_sequence()
    path = bag_path(tmp_path, storage, "unsorted")
    writer, store, serialize = open_writer(path, storage)
    header_stamps = source.timestamps[[0, 1, 2, 4, 3, 5]]  # received in order, stamped out of order
    with writer:
        points = writer.add_connection("/points", "sensor_msgs/msg/PointCloud2", typestore=store)
        for j, stamp in enumerate(header_stamps):
            msg = point_cloud2(store, source[j].points, float(stamp), "lidar", None, "none")
            writer.write(points, int(round(source.timestamps[j] * 1e9)), serialize(msg, "sensor_msgs/msg/PointCloud2"))
    with pytest.raises(DatasetError, match=r"unsorted.*: topic /points, message 4: scan stamp .* is not after the "
                                           r"previous message's"):
        load_rosbag(path, poses_file=str(write_tum(tmp_path, source)))


def write_tum(tmp_path, source):
    from locbench.types import rotation_to_quaternion

    rows = []
    for t, m in zip(source.frame_timestamps, source.frame_poses):
        q = rotation_to_quaternion(m[:3, :3])
        values = [*m[:3, 3], q[1], q[2], q[3], q[0]]
        rows.append(f"{t:.9f} " + " ".join(f"{v:.12g}" for v in values))
    path = tmp_path / "poses.tum"
    path.write_text("\n".join(rows) + "\n")
    return path


def write_ros1_with_odometry(path, source, cloud=None, odometry_stamp=None):
    """A ROS 1 bag of /points and /odom written message by message, so a test can bend one:
    cloud(j, msg) may change scan j's message, odometry_stamp(j, stamp) its pose stamp."""
    from rosbags.rosbag1 import Writer

    store = _store("ros1")
    with Writer(path) as writer:
        points = writer.add_connection("/points", "sensor_msgs/msg/PointCloud2", typestore=store)
        odom = writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=store)
        for j in range(len(source)):
            frame = source[j]
            ns = int(round(frame.timestamp * 1e9))
            msg = point_cloud2(store, frame.points, frame.timestamp, "lidar", None, "none")
            if cloud is not None:
                cloud(j, msg)
            writer.write(points, ns, store.serialize_ros1(msg, "sensor_msgs/msg/PointCloud2"))
            stamp = frame.timestamp if odometry_stamp is None else odometry_stamp(j, frame.timestamp)
            msg = odometry(store, frame.pose.matrix, stamp)
            writer.write(odom, ns, store.serialize_ros1(msg, "nav_msgs/msg/Odometry"))
    return path


def test_unsorted_pose_stamps_are_an_error(tmp_path):
    path = write_ros1_with_odometry(tmp_path / "odo.bag", make_sequence(),
                                    odometry_stamp=lambda j, stamp: stamp - 0.25 if j == 3 else stamp)
    with pytest.raises(DatasetError, match=r"odo\.bag: topic /odom, message 3: pose stamp .* is before the previous"):
        load_rosbag(path)


@pytest.mark.parametrize("storage", ["ros1", "sqlite3", "mcap"])
def test_truncated_bag_is_a_dataset_error_naming_it(tmp_path, storage):
    path = write_rosbag(bag_path(tmp_path, storage, "cut"), make_sequence(), storage=storage)
    data_file = path if storage == "ros1" else next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
    data = data_file.read_bytes()
    data_file.write_bytes(data[: len(data) // 2])
    message = r"cut(\.bag)?: cannot open the bag: .*\(truncated, unindexed or not a bag\?\)"
    with pytest.raises(DatasetError, match=message):
        dataset = load_rosbag(path)
        for seq in dataset.sequences.values():  # a bag whose index survived fails on reading a frame
            for j in range(len(seq)):
                seq[j]


def test_truncated_message_names_bag_topic_and_message(tmp_path):
    def claim_more_points(j, msg):
        if j == 2:  # claims more points than its data holds
            msg.width += 10
            msg.row_step += 10 * msg.point_step

    path = write_ros1_with_odometry(tmp_path / "short.bag", make_sequence(), cloud=claim_more_points)
    seq = load_rosbag(path).sequences["short"]
    seq[1]
    with pytest.raises(DatasetError, match=r"short\.bag, topic /points, message 2: .*truncated message"):
        seq[2]


def test_missing_path_and_non_bag(tmp_path):
    with pytest.raises(DatasetError, match="bag does not exist"):
        load_rosbag(tmp_path / "nope.bag")
    (tmp_path / "folder").mkdir()
    with pytest.raises(DatasetError, match="not a ROS 2 bag"):
        load_rosbag(tmp_path / "folder")
    path = write_rosbag(tmp_path / "dup", make_sequence(), storage="sqlite3")
    assert "dup" in load_rosbag(next(path.glob("*.db3"))).sequences  # the storage file stands for its bag
    shutil.copytree(path, tmp_path / "other" / "dup")
    with pytest.raises(DatasetError, match="two bags share a name"):
        load_rosbag(f"{path},{tmp_path / 'other' / 'dup'}")


# -- PointCloud2 decoding -------------------------------------------------------------------

class Field:
    def __init__(self, name, offset, datatype, count=1):
        self.name, self.offset, self.datatype, self.count = name, offset, datatype, count


class Cloud:
    def __init__(self, records: np.ndarray, fields, height=1, row_pad=0, big=False):
        step = records.dtype.itemsize
        width = len(records) // height
        rows = records.tobytes()
        if row_pad:
            rows = b"".join(rows[r * width * step:(r + 1) * width * step] + b"\0" * row_pad for r in range(height))
        self.fields, self.point_step, self.row_step = fields, step, width * step + row_pad
        self.height, self.width, self.is_bigendian = height, width, big
        self.data = np.frombuffer(rows, dtype=np.uint8)


@pytest.mark.parametrize("big", [False, True])
def test_decode_padded_organised_big_endian_with_nans(big):
    order = ">" if big else "<"
    dtype = np.dtype({"names": ["x", "y", "z", "intensity", "ring", "t"],
                      "formats": [order + "f4"] * 4 + [order + "u2", order + "u4"],
                      "offsets": [0, 4, 8, 16, 20, 24], "itemsize": 32})
    records = np.zeros(12, dtype)
    records["x"] = np.arange(12) + 1.0
    records["y"], records["z"], records["intensity"] = 2.0, 3.0, 7.0
    records["ring"] = np.arange(12) % 4
    records["t"] = np.arange(12) * 1000
    records["x"][5] = np.nan  # no return, as organised Ouster clouds write it
    records["x"][7] = records["y"][7] = records["z"][7] = 0.0  # the other "no return" convention
    fields = [Field("x", 0, 7), Field("y", 4, 7), Field("z", 8, 7), Field("intensity", 16, 7), Field("ring", 20, 4),
              Field("t", 24, 6)]
    decoded = decode_point_cloud2(Cloud(records, fields, height=3, row_pad=8, big=big), 10.0)
    keep = [i for i in range(12) if i not in (5, 7)]
    np.testing.assert_array_equal(decoded.points[:, 0], records["x"][keep])
    np.testing.assert_array_equal(decoded.points[:, 3], 7.0)
    np.testing.assert_array_equal(decoded.ring, records["ring"][keep])
    np.testing.assert_allclose(decoded.point_times, np.asarray(keep) * 1e-6)
    assert decode_point_cloud2(Cloud(records, fields), 10.0, time_field="").point_times is None
    with pytest.raises(DatasetError, match="no per-point time field 'time'"):
        decode_point_cloud2(Cloud(records, fields), 10.0, time_field="time")
    with pytest.raises(DatasetError, match="no z field"):
        decode_point_cloud2(Cloud(records, fields[:2]), 10.0)


def test_time_units():
    stamp = 1_700_000_000.5
    rel_s = np.array([0.0, 0.05, 0.099])
    np.testing.assert_allclose(seconds_from_time_field(rel_s.astype(np.float32), stamp), rel_s, atol=1e-8)
    np.testing.assert_allclose(seconds_from_time_field(rel_s + stamp, stamp), rel_s, atol=1e-6)
    ns = np.round(rel_s * 1e9).astype(np.uint32)
    np.testing.assert_allclose(seconds_from_time_field(ns, stamp), rel_s, atol=1e-9)
    absolute_ns = np.round(rel_s * 1e9).astype(np.uint64) + np.uint64(int(stamp * 1e9))
    np.testing.assert_allclose(seconds_from_time_field(absolute_ns, stamp), rel_s, atol=1e-9)
    np.testing.assert_allclose(seconds_from_time_field(absolute_ns.astype(np.float64), stamp), rel_s, atol=1e-6)
