"""Writing a locbench Sequence as a ROS bag (ROS 1, ROS 2 sqlite3 or mcap) with `rosbags`' writers.

Used by the tests, the decode benchmark and anyone who wants a simulated world as a bag. Scans go to
a `sensor_msgs/PointCloud2` topic (packed x, y, z, intensity float32, optionally a ring uint16 and a
per-point time field: uint32 ns `t` as Ouster writes it, or float32 s `time` as Velodyne drivers do),
ground truth to a `nav_msgs/Odometry` topic or to `/tf` (parent `world`, child `sensor`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np

from locbench.types import Sequence, rotation_to_quaternion

Storage = Literal["ros1", "sqlite3", "mcap"]
PointTime = Literal["none", "uint32_ns", "float32_s", "float64_abs_s"]
TIME_LAYOUT = {"uint32_ns": ("t", 6, "<u4"), "float32_s": ("time", 7, "<f4"), "float64_abs_s": ("timestamp", 8, "<f8")}


def _store(storage: Storage):
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if storage == "ros1" else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in store.types:  # the ROS 1 store lacks it; the definition is one line
        from rosbags.typesys import get_types_from_msg

        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    return store


def _stamp(store, seconds: float):
    ns = int(round(seconds * 1e9))
    return store.types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def point_cloud2(store, points: np.ndarray, stamp_s: float, frame_id: str, point_times: np.ndarray | None,
                 point_time: PointTime, ring: np.ndarray | None = None):
    """A PointCloud2 message object (rosbags types) of float32 points (N, 3|4)."""
    field_type = store.types["sensor_msgs/msg/PointField"]
    names, formats, datatypes = ["x", "y", "z", "intensity"], ["<f4"] * 4, [7] * 4
    if ring is not None:
        names, formats, datatypes = names + ["ring"], formats + ["<u2"], datatypes + [4]
    if point_time != "none":
        name, datatype, fmt = TIME_LAYOUT[point_time]
        names, formats, datatypes = names + [name], formats + [fmt], datatypes + [datatype]
    dtype = np.dtype({"names": names, "formats": formats}, align=True)
    records = np.zeros(len(points), dtype=dtype)
    for column, name in enumerate(("x", "y", "z")):
        records[name] = points[:, column]
    if points.shape[1] > 3:
        records["intensity"] = points[:, 3]
    if ring is not None:
        records["ring"] = ring
    if point_time != "none":
        t = np.zeros(len(points)) if point_times is None else np.asarray(point_times, dtype=np.float64)
        if point_time == "uint32_ns":
            records["t"] = np.round(t * 1e9).astype(np.uint32)
        elif point_time == "float32_s":
            records["time"] = t
        else:
            records["timestamp"] = t + stamp_s
    fields = [field_type(name=n, offset=dtype.fields[n][1], datatype=d, count=1) for n, d in zip(names, datatypes)]
    header = _header(store, stamp_s, frame_id)
    return store.types["sensor_msgs/msg/PointCloud2"](
        header=header, height=1, width=len(points), fields=fields, is_bigendian=False,
        point_step=dtype.itemsize, row_step=dtype.itemsize * len(points),
        data=np.frombuffer(records.tobytes(), dtype=np.uint8), is_dense=True)


def _header(store, stamp_s: float, frame_id: str):
    kwargs = {"stamp": _stamp(store, stamp_s), "frame_id": frame_id}
    if store.types["std_msgs/msg/Header"].__dataclass_fields__.get("seq") is not None:
        kwargs["seq"] = 0
    return store.types["std_msgs/msg/Header"](**kwargs)


def _pose_parts(store, pose: np.ndarray):
    q = rotation_to_quaternion(pose[:3, :3])
    point = store.types["geometry_msgs/msg/Point"](x=float(pose[0, 3]), y=float(pose[1, 3]), z=float(pose[2, 3]))
    vector = store.types["geometry_msgs/msg/Vector3"](x=float(pose[0, 3]), y=float(pose[1, 3]), z=float(pose[2, 3]))
    quaternion = store.types["geometry_msgs/msg/Quaternion"](x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0]))
    return point, vector, quaternion


def odometry(store, pose: np.ndarray, stamp_s: float):
    point, _, quaternion = _pose_parts(store, pose)
    t = store.types
    covariance = np.zeros(36)
    return t["nav_msgs/msg/Odometry"](
        header=_header(store, stamp_s, "world"), child_frame_id="sensor",
        pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=t["geometry_msgs/msg/Pose"](position=point,
                                                                                     orientation=quaternion),
                                                      covariance=covariance),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](linear=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                               angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
            covariance=covariance))


def tf_message(store, transforms: list[tuple[str, str, np.ndarray]], stamp_s: float):
    t = store.types
    out = []
    for parent, child, pose in transforms:
        _, vector, quaternion = _pose_parts(store, pose)
        out.append(t["geometry_msgs/msg/TransformStamped"](
            header=_header(store, stamp_s, parent), child_frame_id=child,
            transform=t["geometry_msgs/msg/Transform"](translation=vector, rotation=quaternion)))
    return t["tf2_msgs/msg/TFMessage"](transforms=out)


def open_writer(path: Path, storage: Storage):
    """(rosbags writer, typestore, serialize(msg, msgtype) -> bytes) for a new bag at `path`; use the
    writer as a context manager."""
    store = _store(storage)
    serialize = store.serialize_ros1 if storage == "ros1" else store.serialize_cdr
    if storage == "ros1":
        from rosbags.rosbag1 import Writer

        return Writer(path), store, serialize
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    return Writer(path, version=9, storage_plugin=plugin), store, serialize


def write_rosbag(path: Path, sequence: Sequence, *, storage: Storage = "ros1", point_time: PointTime = "none",
                 poses: Literal["odometry", "tf", "none"] = "odometry", points_topic: str = "/points",
                 pose_topic: str = "/odom", frames: list[int] | None = None, with_ring: bool = False) -> Path:
    """Write `sequence`'s frames (or those listed in `frames`) into a bag at `path` (a `.bag` file for
    ros1, a folder for sqlite3 / mcap). Each scan is received at its stamp; poses are written at the
    scan stamps. Returns the path."""
    writer, store, serialize = open_writer(path, storage)
    with writer:
        points_conn = writer.add_connection(points_topic, "sensor_msgs/msg/PointCloud2", typestore=store)
        pose_conn = None
        if poses == "odometry":
            pose_conn = writer.add_connection(pose_topic, "nav_msgs/msg/Odometry", typestore=store)
        elif poses == "tf":
            pose_conn = writer.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=store)
        for i in (range(len(sequence)) if frames is None else frames):
            frame = sequence[i]
            receive_ns = int(round(frame.timestamp * 1e9))
            ring = (np.arange(len(frame.points)) % 32).astype(np.uint16) if with_ring else None
            msg = point_cloud2(store, frame.points, frame.timestamp, "sensor", frame.point_times, point_time, ring)
            writer.write(points_conn, receive_ns, serialize(msg, "sensor_msgs/msg/PointCloud2"))
            if pose_conn is not None and frame.pose is not None:
                if poses == "odometry":
                    writer.write(pose_conn, receive_ns, serialize(odometry(store, frame.pose.matrix, frame.timestamp),
                                                                  "nav_msgs/msg/Odometry"))
                else:
                    msg = tf_message(store, [("world", "sensor", frame.pose.matrix)], frame.timestamp)
                    writer.write(pose_conn, receive_ns, serialize(msg, "tf2_msgs/msg/TFMessage"))
    return Path(path)
