"""ROS bag loader (`rosbag:PATH[,PATH...]`): ROS 1 `.bag` and ROS 2 bags (sqlite3 `.db3` or `.mcap`
storage) read with the pure-Python `rosbags` library (imported only here, only when a bag is opened).

Each bag is one sequence named after the bag (file stem of a `.bag`, folder name of a ROS 2 bag),
or, with `windows`, one sequence per time window. Scans come from a `sensor_msgs/PointCloud2`
topic (decoded by `locbench.datasets.pointcloud2`, per-point time included); the scan stamp is the
message's header stamp (or its receive time, `stamp: receive`). Ground truth T_world_sensor =
T_world_body(stamp + time_offset_s) . T_body_sensor, where T_world_body comes from one of
- a pose topic: `nav_msgs/Odometry`, `geometry_msgs/PoseStamped`, `PoseWithCovarianceStamped` or
  `TransformStamped` (found automatically when the bag has exactly one Odometry/PoseStamped topic);
- `/tf` (+ `/tf_static`) between two named frames (`tf_frames: [parent, child]`; a chain of edges
  through intermediate frames is composed, each edge interpolated);
- a TUM file (`t tx ty tz qx qy qz qw`) or a KITTI file plus a times file (`poses_file`,
  `poses_times_file`);
interpolated to the scan stamps (lerp + slerp). Scans outside the pose time range are dropped and
counted (`scans_outside_poses` in the sequence metadata). Points are read from the bag only when
a frame is indexed (the bag's index is used to seek to the message).

Errors are DatasetErrors naming the bag, the topic and the message index.
"""

from __future__ import annotations

import os
import struct
import threading
from collections import defaultdict, deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Literal

import numpy as np
from pydantic import Field

from locbench.config import StrictModel, build_config
from locbench.datasets.common import interpolate_poses, read_times, retrieval_radii, xyzrpy_to_matrix
from locbench.posefiles import read_pose_file
from locbench.datasets.pointcloud2 import decode_point_cloud2
from locbench.errors import DatasetError
from locbench.types import Dataset, Sequence, Splits, pose_problem, quaternion_to_rotation

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
POSE_TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped",
              "geometry_msgs/msg/PoseWithCovarianceStamped", "geometry_msgs/msg/TransformStamped")
AUTO_POSE_TYPES = POSE_TYPES[:2]  # what is picked without a pose_topic option
TF_TYPE = "tf2_msgs/msg/TFMessage"
TF_TOPICS = ("/tf", "/tf_static")


class RosbagOptions(StrictModel):
    """`dataset_options` of the rosbag loader (unknown keys are rejected)."""

    points_topic: str | None = Field(None, description="PointCloud2 topic; None: the bag's only one")
    pose_topic: str | None = Field(None, description="Odometry / PoseStamped / PoseWithCovarianceStamped"
                                   " / TransformStamped topic; None: the bag's only Odometry or PoseStamped")
    tf_frames: tuple[str, str] | None = Field(None, description="(parent, child): poses from /tf")
    poses_file: str | None = Field(None, description="TUM file, or KITTI file with poses_times_file")
    poses_times_file: str | None = None
    body_to_sensor: list[float] | None = Field(
        None, description="T_body_sensor: x y z roll pitch yaw (m, rad, R = Rz Ry Rx) or 16 numbers "
        "(4x4 row-major); None: identity (the poses are the sensor's)")
    time_offset_s: float = Field(0.0, description="pose time = scan stamp + this")
    point_time_field: str | None = Field(None, description="None: auto-detect; '': ignore per-point time")
    stamp: Literal["header", "receive"] = "header"
    windows: dict[str, tuple[float, float]] | None = Field(
        None, description="name -> (start_s, end_s) relative to each bag's first scan: one sequence each")
    environment: Literal["outdoor", "indoor"] = "outdoor"
    sensor: str = "unknown"
    name: str | None = None


def _rosbags():
    try:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover - a dependency in pyproject.toml
        raise DatasetError("the rosbag loader needs the `rosbags` package (pip install rosbags)") from exc
    return AnyReader, AnyReaderError, Stores, get_typestore


def bag_paths(path: str | os.PathLike) -> list[Path]:
    """The bags of `rosbag:A[,B,...]`: ROS 1 files or ROS 2 bag folders (a .db3/.mcap file inside a
    ROS 2 bag folder stands for its folder). Names after the first may be relative to its folder."""
    parts = [p.strip() for p in str(path).split(",") if p.strip()]
    if not parts:
        raise DatasetError("the rosbag loader needs a path (rosbag:PATH[,PATH...])")
    out: list[Path] = []
    for part in parts:
        p = Path(part).expanduser()
        if not p.exists() and out and not p.is_absolute():
            p = out[0].parent / p
        if not p.exists():
            raise DatasetError("bag does not exist", path=p)
        if p.is_file() and p.suffix in (".db3", ".mcap") and (p.parent / "metadata.yaml").exists():
            p = p.parent
        if p.is_dir() and not (p / "metadata.yaml").exists():
            raise DatasetError("a folder that is not a ROS 2 bag (no metadata.yaml)", path=p)
        if p.is_file() and p.suffix != ".bag":
            raise DatasetError(f"not a bag: expected a ROS 1 .bag file or a ROS 2 bag folder, got {p.suffix!r}",
                               path=p)
        out.append(p.resolve())
    names = [bag_name(p) for p in out]
    if len(set(names)) != len(names):
        raise DatasetError(f"two bags share a name ({', '.join(names)}); sequences are named after bags")
    return out


def bag_name(path: Path) -> str:
    return path.stem if path.suffix == ".bag" else path.name


def storage_of(path: Path) -> str:
    if path.suffix == ".bag":
        return "ros1"
    kinds = {p.suffix for p in path.iterdir()}
    return "ros2-mcap" if ".mcap" in kinds else "ros2-sqlite3"


def header_stamp_ns(raw: bytes | memoryview, ros2: bool) -> int:
    """The std_msgs/Header stamp (ns) at the start of a serialised message, without deserialising
    the rest (a PointCloud2's data). ROS 1: uint32 seq, uint32 sec, uint32 nsec; CDR: 4-byte
    encapsulation header (byte 1: 0 big-endian, 1 little-endian), int32 sec, uint32 nanosec."""
    if ros2:
        order = "<" if raw[1] == 1 else ">"
        sec, nsec = struct.unpack_from(order + "iI", raw, 4)
    else:
        sec, nsec = struct.unpack_from("<II", raw, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


def _matrix(position: Any, orientation: Any) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = quaternion_to_rotation(np.array([orientation.w, orientation.x, orientation.y, orientation.z]))
    m[:3, 3] = [position.x, position.y, position.z]
    return m


def pose_of_message(msg: Any, msgtype: str) -> tuple[int, np.ndarray]:
    """(header stamp ns, 4x4 pose) of an Odometry / PoseStamped / PoseWithCovarianceStamped /
    TransformStamped message."""
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    if msgtype == "nav_msgs/msg/Odometry" or msgtype == "geometry_msgs/msg/PoseWithCovarianceStamped":
        pose = msg.pose.pose
        return stamp, _matrix(pose.position, pose.orientation)
    if msgtype == "geometry_msgs/msg/PoseStamped":
        return stamp, _matrix(msg.pose.position, msg.pose.orientation)
    if msgtype == "geometry_msgs/msg/TransformStamped":
        return stamp, _matrix(msg.transform.translation, msg.transform.rotation)
    raise ValueError(msgtype)


def extrinsic_matrix(values: list[float] | None) -> np.ndarray:
    """T_body_sensor from 6 numbers (x y z roll pitch yaw) or 16 (row-major 4x4); identity for None."""
    if values is None:
        return np.eye(4)
    if len(values) == 6:
        return xyzrpy_to_matrix(values)
    if len(values) == 16:
        m = np.asarray(values, dtype=np.float64).reshape(4, 4)
        problem = pose_problem(m)
        if problem:
            raise DatasetError(f"dataset_options body_to_sensor: {problem}")
        return m
    raise DatasetError(f"dataset_options body_to_sensor: expected 6 numbers (x y z roll pitch yaw) or 16 "
                       f"(4x4 row-major), got {len(values)}")


@dataclass
class TopicInfo:
    msgtype: str
    count: int
    start_ns: int | None = None
    end_ns: int | None = None

    def summary(self) -> dict[str, Any]:
        seen = self.start_ns is not None and self.end_ns is not None
        duration = (self.end_ns - self.start_ns) * 1e-9 if seen else 0.0
        rate = (self.count - 1) / duration if duration > 0 and self.count > 1 else None
        return {"type": self.msgtype, "messages": self.count, "duration_s": round(duration, 3),
                "rate_hz": round(rate, 3) if rate else None}


@dataclass
class BagIndex:
    """What one pass over a bag found: scans (receive time ns, stamp s, ordinal among messages with
    the same receive time) and T_world_body samples (stamps s, poses (M, 4, 4))."""

    path: Path
    storage: str
    topics: dict[str, TopicInfo]
    points_topic: str
    scan_receive_ns: list[int] = field(default_factory=list)
    scan_ordinal: list[int] = field(default_factory=list)
    scan_stamps_s: list[float] = field(default_factory=list)
    pose_source: str = ""
    pose_stamps_s: np.ndarray | None = None
    poses: np.ndarray | None = None


def _listing(topics: dict[str, TopicInfo], types: Iterable[str] | None = None) -> str:
    rows = [f"{t} ({info.msgtype}, {info.count} messages)" for t, info in sorted(topics.items())
            if types is None or info.msgtype in types]
    return "; ".join(rows) or "(none)"


class BagReader:
    """An open AnyReader over one bag, opened on first use and shared by the sequence's frames."""

    def __init__(self, path: Path):
        self.path = path
        self._reader = None
        self._lock = threading.Lock()

    def _translate(self, exc: Exception, what: str) -> DatasetError:
        return DatasetError(f"cannot {what}: {exc} (truncated, unindexed or not a bag?)", path=self.path)

    def open(self):
        if self._reader is None:
            AnyReader, AnyReaderError, Stores, get_typestore = _rosbags()
            store = get_typestore(Stores.ROS1_NOETIC if self.path.suffix == ".bag" else Stores.ROS2_HUMBLE)
            try:
                reader = AnyReader([self.path], default_typestore=store)
                reader.open()
            except Exception as exc:  # rosbags raises several reader error types (and struct/EOF)
                raise self._translate(exc, "open the bag") from None
            self._reader = reader
        return self._reader

    @property
    def ros2(self) -> bool:
        return self.path.suffix != ".bag"

    def connections(self, topic: str):
        return [c for c in self.open().connections if c.topic == topic]

    def messages(self, topic: str, start: int | None = None, stop: int | None = None):
        reader = self.open()
        try:
            yield from reader.messages(self.connections(topic), start=start, stop=stop)
        except DatasetError:
            raise
        except Exception as exc:
            raise self._translate(exc, f"read topic {topic}") from None

    def deserialize(self, raw, msgtype: str, topic: str, index: int):
        try:
            return self.open().deserialize(raw, msgtype)
        except Exception as exc:
            raise DatasetError(f"topic {topic}, message {index}: cannot deserialise {msgtype} ({exc})",
                               path=self.path) from None

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def __getstate__(self):  # frames may be sent to worker processes: reopen there
        return {"path": self.path}

    def __setstate__(self, state):
        self.__init__(state["path"])


def _topics(reader: BagReader) -> dict[str, TopicInfo]:
    out: dict[str, TopicInfo] = {}
    for c in reader.open().connections:
        info = out.setdefault(c.topic, TopicInfo(c.msgtype, 0))
        info.count += int(c.msgcount)
    return out


def _pick(topics: dict[str, TopicInfo], wanted: str | None, types: tuple[str, ...], what: str,
          path: Path, required: bool = True) -> str | None:
    if wanted is not None:
        if wanted not in topics:
            raise DatasetError(f"no topic {wanted!r} ({what}); topics: {_listing(topics)}", path=path)
        if topics[wanted].msgtype not in types:
            raise DatasetError(f"topic {wanted} is {topics[wanted].msgtype}, not {' / '.join(types)} ({what})",
                               path=path)
        return wanted
    found = [t for t, info in topics.items() if info.msgtype in types]
    if len(found) == 1:
        return found[0]
    if not found and not required:
        return None
    option = "points_topic" if types == (POINTCLOUD2,) else "pose_topic"
    if not found:
        raise DatasetError(f"no {' / '.join(types)} topic ({what}); topics: {_listing(topics)}", path=path)
    raise DatasetError(f"{len(found)} {' / '.join(types)} topics ({what}); choose one with dataset_options "
                       f"{option}: {_listing(topics, types)}", path=path)


def _index_scans(reader: BagReader, index: BagIndex, stamp: str) -> None:
    info = index.topics[index.points_topic]
    last_receive, ordinal = None, 0
    for number, (_, receive_ns, raw) in enumerate(reader.messages(index.points_topic)):
        if stamp == "header":
            try:
                stamp_ns = header_stamp_ns(raw, reader.ros2)
            except struct.error:
                raise DatasetError(f"topic {index.points_topic}, message {number}: too short for a header "
                                   f"({len(raw)} bytes)", path=reader.path) from None
        else:
            stamp_ns = receive_ns
        ordinal = ordinal + 1 if receive_ns == last_receive else 0
        last_receive = receive_ns
        stamp_s = stamp_ns / 1e9
        if index.scan_stamps_s and stamp_s <= index.scan_stamps_s[-1]:
            raise DatasetError(f"topic {index.points_topic}, message {number}: scan stamp {stamp_s:.9f} s is not "
                               f"after the previous message's {index.scan_stamps_s[-1]:.9f} s (unsorted or "
                               "duplicate scan times)", path=reader.path)
        index.scan_receive_ns.append(receive_ns)
        index.scan_ordinal.append(ordinal)
        index.scan_stamps_s.append(stamp_s)
        info.start_ns = receive_ns if info.start_ns is None else info.start_ns
        info.end_ns = receive_ns
    if not index.scan_stamps_s:
        raise DatasetError(f"topic {index.points_topic} has no messages", path=reader.path)


def _read_pose_topic(reader: BagReader, topic: str, msgtype: str, info: TopicInfo) -> tuple[np.ndarray, np.ndarray]:
    stamps, poses = [], []
    for number, (_, receive_ns, raw) in enumerate(reader.messages(topic)):
        msg = reader.deserialize(raw, msgtype, topic, number)
        stamp_ns, pose = pose_of_message(msg, msgtype)
        problem = pose_problem(pose)
        if problem:
            raise DatasetError(f"topic {topic}, message {number}: {problem}", path=reader.path)
        if stamps and stamp_ns / 1e9 < stamps[-1]:
            raise DatasetError(f"topic {topic}, message {number}: pose stamp {stamp_ns / 1e9:.9f} s is before the "
                               f"previous message's {stamps[-1]:.9f} s (unsorted pose times)", path=reader.path)
        stamps.append(stamp_ns / 1e9)
        poses.append(pose)
        info.start_ns = receive_ns if info.start_ns is None else info.start_ns
        info.end_ns = receive_ns
    if not poses:
        raise DatasetError(f"pose topic {topic} has no messages", path=reader.path)
    return np.asarray(stamps), np.stack(poses)


def _read_tf(reader: BagReader, topics: dict[str, TopicInfo], parent: str, child: str
             ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """T_parent_child samples from /tf (+ /tf_static), composing a chain of frames. Returns
    (stamps s, poses, the chain of frame names). The chain's sample times are those of its most
    frequent dynamic edge; every other edge is interpolated (static edges are constant)."""
    edges: dict[tuple[str, str], list[tuple[float, np.ndarray]]] = defaultdict(list)
    static: set[tuple[str, str]] = set()
    for topic in TF_TOPICS:
        if topic not in topics or topics[topic].msgtype != TF_TYPE:
            continue
        info = topics[topic]
        for number, (_, receive_ns, raw) in enumerate(reader.messages(topic)):
            info.start_ns = receive_ns if info.start_ns is None else info.start_ns
            info.end_ns = receive_ns
            msg = reader.deserialize(raw, TF_TYPE, topic, number)
            for transform in msg.transforms:
                stamp_ns, pose = pose_of_message(transform, "geometry_msgs/msg/TransformStamped")
                key = (transform.header.frame_id.lstrip("/"), transform.child_frame_id.lstrip("/"))
                edges[key].append((stamp_ns / 1e9, pose))
                if topic == "/tf_static":
                    static.add(key)
    if not edges:
        raise DatasetError(f"tf_frames {parent} -> {child}: no /tf or /tf_static messages; topics: "
                           f"{_listing(topics)}", path=reader.path)
    parent, child = parent.lstrip("/"), child.lstrip("/")
    neighbours: dict[str, list[tuple[str, tuple[str, str], bool]]] = defaultdict(list)
    for a, b in edges:
        neighbours[a].append((b, (a, b), False))
        neighbours[b].append((a, (a, b), True))
    previous: dict[str, tuple[str, tuple[str, str], bool] | None] = {parent: None}
    queue = deque([parent])
    while queue:
        frame = queue.popleft()
        for other, key, inverted in neighbours[frame]:
            if other not in previous:
                previous[other] = (frame, key, inverted)
                queue.append(other)
    if child not in previous:
        frames = sorted({f for key in edges for f in key})
        raise DatasetError(f"tf_frames: no chain of transforms from {parent!r} to {child!r} in /tf; frames: "
                           f"{', '.join(frames)}", path=reader.path)
    chain: list[tuple[tuple[str, str], bool]] = []
    frame = child
    while previous[frame] is not None:
        before, key, inverted = previous[frame]
        chain.append((key, inverted))
        frame = before
    chain.reverse()
    dynamic = [key for key, _ in chain if key not in static]
    driver = max(dynamic, key=lambda k: len(edges[k])) if dynamic else chain[0][0]
    times = np.asarray(sorted({t for t, _ in edges[driver]}))
    total = np.tile(np.eye(4), (len(times), 1, 1))
    for key, inverted in chain:
        samples = sorted(edges[key], key=lambda s: s[0])
        if key in static or len(samples) == 1:
            part = np.broadcast_to(samples[-1][1], (len(times), 4, 4))
        else:
            stamps = np.asarray([s[0] for s in samples])
            inside = (times >= stamps[0]) & (times <= stamps[-1])
            times, total = times[inside], total[inside]
            part = interpolate_poses(times, stamps, np.stack([s[1] for s in samples]))
        part = np.linalg.inv(part) if inverted else part
        total = total @ part
    names = [parent] + [(key[0] if inverted else key[1]) for key, inverted in chain]
    return times, total, names


def _beside(bag: Path, name: str) -> Path:
    """A file named in the options: as given, else relative to the bag's folder."""
    path = Path(name).expanduser()
    if not path.is_absolute() and not path.exists():
        path = bag.parent / path
    if not path.is_file():
        raise DatasetError("file named in dataset_options does not exist", path=path)
    return path


def index_bag(path: Path, options: RosbagOptions) -> tuple[BagIndex, BagReader]:
    """One pass over a bag: its topics, the scan stamps (header only, no point decoding) and the
    T_world_body samples."""
    reader = BagReader(path)
    topics = _topics(reader)
    points_topic = _pick(topics, options.points_topic, (POINTCLOUD2,), "scans", path)
    index = BagIndex(path, storage_of(path), topics, points_topic)
    _index_scans(reader, index, options.stamp)
    if options.poses_file is not None:
        pose_path = _beside(path, options.poses_file)
        poses, stamps, fmt = read_pose_file(pose_path)
        if stamps is None:
            if options.poses_times_file is None:
                raise DatasetError("a KITTI poses_file needs poses_times_file (one time in s per pose)",
                                   path=pose_path)
            times_path = _beside(path, options.poses_times_file)
            stamps = read_times(times_path)
            if len(stamps) != len(poses):
                raise DatasetError(f"{len(stamps)} times for {len(poses)} poses in {pose_path}", path=times_path,
                                   line=min(len(stamps), len(poses)) + 1)
        index.pose_source = f"{fmt} file {pose_path}"
        index.pose_stamps_s, index.poses = np.asarray(stamps, dtype=np.float64), poses
    elif options.tf_frames is not None:
        stamps, poses, chain = _read_tf(reader, topics, *options.tf_frames)
        index.pose_source = "/tf " + " -> ".join(chain)
        index.pose_stamps_s, index.poses = stamps, poses
    else:
        pose_topic = _pick(topics, options.pose_topic, POSE_TYPES if options.pose_topic else AUTO_POSE_TYPES,
                           "poses", path, required=False)
        if pose_topic is None:
            raise DatasetError("no poses: the bag has no Odometry or PoseStamped topic; give dataset_options "
                               f"pose_topic, tf_frames or poses_file; topics: {_listing(topics)}", path=path)
        index.pose_stamps_s, index.poses = _read_pose_topic(reader, pose_topic, topics[pose_topic].msgtype,
                                                            topics[pose_topic])
        index.pose_source = f"topic {pose_topic} ({topics[pose_topic].msgtype})"
    if index.poses is None or not len(index.poses):
        raise DatasetError(f"no poses from {index.pose_source}", path=path)
    return index, reader


class BagScans:
    """Loads scan j of a bag lazily and decodes its PointCloud2 (points and per-point times).

    Frames read in order (the runner's way) stream through one pass over the topic; any other
    access seeks to the message's receive time through the bag's index and streams on from there."""

    SKIP_LIMIT = 32  # messages to read through before seeking is cheaper

    def __init__(self, reader: BagReader, index: BagIndex, keep: np.ndarray, point_time_field: str | None):
        self.reader = reader
        self.topic = index.points_topic
        self.msgtype = index.topics[self.topic].msgtype
        self.numbers = np.nonzero(keep)[0]  # message numbers in the topic of the kept scans
        self.all_receive_ns = np.asarray(index.scan_receive_ns, dtype=np.int64)
        self.all_ordinal = np.asarray(index.scan_ordinal)
        self.stamps = np.asarray(index.scan_stamps_s)[keep]
        self.point_time_field = point_time_field
        self._stream = None  # (iterator over the topic's raw messages, number of its next message)

    def where(self, j: int) -> str:
        return f"{self.reader.path}, topic {self.topic}, message {int(self.numbers[j])}"

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k != "_stream"} | {"_stream": None}

    def _raw(self, number: int, frame: int):
        if self._stream is None or not 0 <= number - self._stream[1] <= self.SKIP_LIMIT:
            start = int(self.all_receive_ns[number])
            messages = self.reader.messages(self.topic, start=start)
            for _ in range(int(self.all_ordinal[number])):  # earlier messages with the same receive time
                next(messages, None)
            self._stream = (messages, number)
        messages, next_number = self._stream
        raw = None
        while next_number <= number:
            item = next(messages, None)
            if item is None:
                self._stream = None
                raise DatasetError(f"topic {self.topic}, message {number}: not found (the bag changed since it "
                                   "was opened?)", path=self.reader.path, frame=frame)
            raw = item[2]
            next_number += 1
        self._stream = (messages, next_number)
        return raw

    def __call__(self, j: int) -> tuple[np.ndarray, np.ndarray | None]:
        number = int(self.numbers[j])
        with self.reader._lock:
            raw = self._raw(number, j)
        msg = self.reader.deserialize(raw, self.msgtype, self.topic, number)
        decoded = decode_point_cloud2(msg, float(self.stamps[j]), time_field=self.point_time_field,
                                      where=self.where(j))
        return decoded.points, decoded.point_times


def _sequences_of_bag(index: BagIndex, reader: BagReader, options: RosbagOptions, t_body_sensor: np.ndarray,
                      several: bool) -> dict[str, Sequence]:
    stamps = np.asarray(index.scan_stamps_s)
    pose_times = stamps + options.time_offset_s
    inside = (pose_times >= index.pose_stamps_s.min()) & (pose_times <= index.pose_stamps_s.max())
    name = bag_name(index.path)
    windows = options.windows or {None: (-np.inf, np.inf)}
    out = {}
    for window, (start, end) in windows.items():
        rel = stamps - stamps[0]
        in_window = (rel >= start) & (rel < end)
        keep = inside & in_window
        seq_name = name if window is None else (f"{name}-{window}" if several else str(window))
        if not keep.any():
            raise DatasetError(f"sequence {seq_name!r}: no scan of topic {index.points_topic} lies within the pose "
                               f"time range {index.pose_stamps_s.min():.3f}-{index.pose_stamps_s.max():.3f} s "
                               f"({index.pose_source}) and the window", path=index.path)
        poses = interpolate_poses(pose_times[keep], index.pose_stamps_s, index.poses) @ t_body_sensor[None]
        scans = BagScans(reader, index, keep, options.point_time_field)
        meta = {"environment": options.environment, "bag": str(index.path), "storage": index.storage,
                "points_topic": index.points_topic, "pose_source": index.pose_source,
                "scans_outside_poses": int((in_window & ~inside).sum())}
        sources = [scans.where(j) for j in range(int(keep.sum()))]
        out[seq_name] = Sequence(seq_name, poses, stamps[keep], scans, meta, sources)
    return out


def load_rosbag(path: str | os.PathLike, *, points_topic: str | None = None, pose_topic: str | None = None,
                tf_frames: tuple[str, str] | list[str] | None = None, poses_file: str | None = None,
                poses_times_file: str | None = None, body_to_sensor: list[float] | None = None,
                time_offset_s: float = 0.0, point_time_field: str | None = None,
                stamp: str = "header", windows: dict[str, Any] | None = None,
                environment: str = "outdoor", sensor: str = "unknown", name: str | None = None) -> Dataset:
    """Open one or several bags (`rosbag:a.bag,b.bag`); options as in RosbagOptions. Splits: map = the
    first sequence, query = the others (a single one is both); override with --map / --query."""
    values = dict(points_topic=points_topic, pose_topic=pose_topic, tf_frames=tf_frames,
                                    poses_file=poses_file, poses_times_file=poses_times_file,
                                    body_to_sensor=body_to_sensor, time_offset_s=time_offset_s,
                                    point_time_field=point_time_field, stamp=stamp, windows=windows,
                                    environment=environment, sensor=sensor, name=name)
    options = build_config(RosbagOptions, values, where="dataset_options (rosbag)")
    t_body_sensor = extrinsic_matrix(options.body_to_sensor)
    paths = bag_paths(path)
    sequences: dict[str, Sequence] = {}
    bags: dict[str, Any] = {}
    for bag in paths:
        index, reader = index_bag(bag, options)
        for seq_name, seq in _sequences_of_bag(index, reader, options, t_body_sensor, len(paths) > 1).items():
            if seq_name in sequences:
                raise DatasetError(f"two sequences named {seq_name!r}", path=bag)
            sequences[seq_name] = seq
        bags[bag_name(bag)] = {"path": str(bag), "storage": index.storage, "points_topic": index.points_topic,
                               "pose_source": index.pose_source, "scans": len(index.scan_stamps_s),
                               "topics": {t: info.summary() for t, info in sorted(index.topics.items())}}
    names = list(sequences)
    splits = Splits(tuple(names[:1]), (), tuple(names[1:]) or tuple(names[:1]))
    meta = {"environment": options.environment, "sensor": options.sensor, "bags": bags,
            **retrieval_radii(options.environment)}
    return Dataset(options.name or "rosbag", sequences, splits, meta)
