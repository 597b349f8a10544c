"""Decoding `sensor_msgs/PointCloud2` payloads with numpy (no ROS install; numpy only).

A PointCloud2 message is described by its fields (name, byte offset, datatype, count), point_step,
row_step, height x width and endianness; `decode_point_cloud2` turns one into float32 points
(N, 3|4) (x, y, z[, intensity]) in the message's frame, the ring (laser) numbers when present and
per-point times in seconds relative to the scan stamp.

Per-point time fields, by the names drivers use: `time`, `t`, `timestamp`, `offset_time`,
`time_offset`. Units are inferred from the datatype and magnitude: integers are nanoseconds
(Ouster's uint32 `t`, Livox's `offset_time`), floats are seconds (Velodyne's float32 `time`) unless
above 1e15 (float nanoseconds); values nearer the scan stamp than zero are absolute (Hesai's
float64 `timestamp`) and are made relative to the scan stamp.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from locbench.errors import DatasetError

# sensor_msgs/PointField datatypes
DATATYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
TIME_FIELDS = ("time", "t", "timestamp", "offset_time", "time_offset")
INTENSITY_FIELDS = ("intensity", "reflectivity")
RING_FIELDS = ("ring", "channel", "laser_id")
ABSOLUTE_NS = 1e15


@dataclass(frozen=True)
class DecodedCloud:
    """points float32 (N, 3|4) x, y, z m [, intensity]; ring (N,) int or None; point_times (N,)
    float64 s relative to the scan stamp or None. Points with a non-finite coordinate and the
    all-zero points organised clouds use for "no return" are left out."""

    points: np.ndarray
    ring: np.ndarray | None
    point_times: np.ndarray | None


def cloud_dtype(fields: list[Any], point_step: int, big_endian: bool) -> np.dtype:
    """numpy structured dtype of one point from PointField-like objects (name, offset, datatype)."""
    order = ">" if big_endian else "<"
    names, formats, offsets = [], [], []
    for f in fields:
        if f.datatype not in DATATYPES:
            raise ValueError(f"field {f.name!r} has unknown PointField datatype {f.datatype}")
        if f.name in names or not f.name:
            continue  # padding fields ("") or duplicates
        names.append(f.name)
        fmt = order + DATATYPES[f.datatype]
        formats.append(fmt if f.count <= 1 else (fmt, (f.count,)))
        offsets.append(f.offset)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})


def seconds_from_time_field(values: np.ndarray, stamp_s: float) -> np.ndarray:
    """Per-point times (s, relative to the scan stamp) from a time field's raw values: integers (and
    floats above 1e15) are nanoseconds, other floats seconds; values nearer the scan stamp than
    zero are absolute and made relative."""
    if not len(values):
        return values.astype(np.float64)
    middle = float(values[len(values) // 2])  # one value decides the unit; a median would sort 50k values
    if np.issubdtype(values.dtype, np.integer) or abs(middle) > ABSOLUTE_NS:
        stamp_ns = stamp_s * 1e9
        if abs(middle - stamp_ns) < abs(middle):  # absolute: subtract in integers (float64 loses ns)
            return (values.astype(np.int64) - int(round(stamp_ns))).astype(np.float64) * 1e-9
        return np.multiply(values, 1e-9, dtype=np.float64)
    if abs(middle - stamp_s) < abs(middle):
        return np.subtract(values, stamp_s, dtype=np.float64)
    return values.astype(np.float64)


def decode_point_cloud2(msg: Any, stamp_s: float, *, time_field: str | None = None,
                        where: str = "PointCloud2") -> DecodedCloud:
    """Decode a deserialised PointCloud2 (rosbags message object). `time_field` names the per-point
    time field (None: the first of TIME_FIELDS present; "" : ignore per-point time)."""
    try:
        dtype = cloud_dtype(list(msg.fields), int(msg.point_step), bool(msg.is_bigendian))
    except ValueError as exc:
        raise DatasetError(f"{where}: {exc}") from None
    names = set(dtype.names or ())
    missing = [a for a in ("x", "y", "z") if a not in names]
    if missing:
        raise DatasetError(f"{where}: no {'/'.join(missing)} field (fields: {', '.join(sorted(names))})")
    height, width = int(msg.height), int(msg.width)
    step, row_step = int(msg.point_step), int(msg.row_step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if row_step < width * step:
        raise DatasetError(f"{where}: row_step {row_step} < width {width} x point_step {step}")
    if data.size < height * row_step:
        raise DatasetError(f"{where}: {data.size} data bytes for {height} rows of {row_step} bytes "
                           "(truncated message)")
    if row_step == width * step:
        records = np.frombuffer(data[: height * row_step].tobytes() if not data.flags.c_contiguous
                                else data[: height * row_step], dtype=dtype)
    else:  # padded rows: keep the first width * point_step bytes of each row
        rows = data[: height * row_step].reshape(height, row_step)[:, : width * step]
        records = np.frombuffer(np.ascontiguousarray(rows), dtype=dtype)
    intensity_name = next((n for n in INTENSITY_FIELDS if n in names), None)
    points = np.empty((len(records), 4 if intensity_name else 3), dtype=np.float32)
    for column, name in enumerate(("x", "y", "z")):
        points[:, column] = records[name]
    if intensity_name:
        points[:, 3] = records[intensity_name]
    if time_field is None:
        time_field = next((n for n in TIME_FIELDS if n in names), "")
    elif time_field and time_field not in names:
        raise DatasetError(f"{where}: no per-point time field {time_field!r} "
                           f"(fields: {', '.join(sorted(names))})")
    times = seconds_from_time_field(records[time_field], stamp_s) if time_field else None
    ring_name = next((n for n in RING_FIELDS if n in names), None)
    ring = records[ring_name].astype(np.int32) if ring_name else None
    x, y, z = records["x"], records["y"], records["z"]
    squared = x * x + y * y + z * z  # NaN or inf where a coordinate is; 0 for the all-zero points
    keep = (squared > 0) & (squared < np.inf)
    if not keep.all():
        points = points[keep]
        times = times[keep] if times is not None else None
        ring = ring[keep] if ring is not None else None
    return DecodedCloud(points, ring, times)
