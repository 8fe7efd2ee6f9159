"""Message <-> numpy conversions and QoS profiles for ctramp_mapping (no Node, no rclpy.init).

Large arrays are assigned as array.array built from numpy bytes, never Python lists.
"""
from __future__ import annotations

import array
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from ctramp_msgs.msg import HeightMap, Trajectory
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from sensor_msgs.msg import PointCloud2, PointField

# Maps: late subscribers must get the latest one (nav2's LatchedPublisherQoS).
MAP_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
SENSOR_QOS = qos_profile_sensor_data

_FIELD_DTYPES = {
    PointField.INT8: "i1", PointField.UINT8: "u1", PointField.INT16: "i2", PointField.UINT16: "u2",
    PointField.INT32: "i4", PointField.UINT32: "u4", PointField.FLOAT32: "f4", PointField.FLOAT64: "f8",
}


def stamp_to_s(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def s_to_stamp(t_s: float) -> Time:
    sec = int(np.floor(t_s))
    nsec = int(round((t_s - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return Time(sec=sec, nanosec=nsec)


def float32_array(values: np.ndarray) -> array.array:
    out = array.array("f")
    out.frombytes(np.ascontiguousarray(values, dtype=np.float32).tobytes())
    return out


def float64_array(values: np.ndarray) -> array.array:
    out = array.array("d")
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


def pointcloud2_to_xyz(msg: PointCloud2) -> np.ndarray:
    """(N, 3) float32 x, y, z of every point (NaN kept; the fusion drops them).

    Honours field offsets and datatypes, point_step, row_step padding and is_bigendian.
    Raises ValueError for a cloud without x/y/z fields or with inconsistent sizes.
    """
    fields = {f.name: f for f in msg.fields}
    missing = [n for n in "xyz" if n not in fields]
    if missing:
        raise ValueError(f"PointCloud2 has no field(s) {', '.join(missing)}")
    endian = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for n in "xyz":
        f = fields[n]
        if f.datatype not in _FIELD_DTYPES:
            raise ValueError(f"PointCloud2 field {n} has unknown datatype {f.datatype}")
        names.append(n)
        formats.append(endian + _FIELD_DTYPES[f.datatype])
        offsets.append(f.offset)
    step = int(msg.point_step)
    width, height = int(msg.width), int(msg.height)
    if width * height == 0:
        return np.empty((0, 3), np.float32)
    if step <= 0 or max(o + np.dtype(fm).itemsize for o, fm in zip(offsets, formats)) > step:
        raise ValueError(f"PointCloud2 point_step {step} is too small for its fields")
    row_step = int(msg.row_step) or step * width
    if row_step < step * width or len(msg.data) < row_step * (height - 1) + step * width:
        raise ValueError(f"PointCloud2 data ({len(msg.data)} B) is shorter than "
                         f"{height} rows x {row_step} B (width {width}, point_step {step})")
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step})
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if height == 1 or row_step == step * width:
        recs = np.frombuffer(buf, dtype=dtype, count=width * height)
    else:  # padded rows: gather each row's points
        rows = np.lib.stride_tricks.as_strided(buf, shape=(height, step * width), strides=(row_step, 1))
        recs = np.frombuffer(np.ascontiguousarray(rows).tobytes(), dtype=dtype, count=width * height)
    out = np.empty((recs.shape[0], 3), np.float32)
    out[:, 0], out[:, 1], out[:, 2] = recs["x"], recs["y"], recs["z"]
    return out


def xyz_to_pointcloud2(points: np.ndarray, frame_id: str, stamp_s: float) -> PointCloud2:
    """Unorganised little-endian float32 x, y, z cloud (height 1)."""
    pts = np.ascontiguousarray(points, dtype="<f4").reshape(-1, 3)
    msg = PointCloud2()
    msg.header.frame_id = frame_id
    msg.header.stamp = s_to_stamp(stamp_s)
    msg.height, msg.width = 1, pts.shape[0]
    msg.fields = [PointField(name=n, offset=4 * k, datatype=PointField.FLOAT32, count=1)
                  for k, n in enumerate("xyz")]
    msg.is_bigendian = False
    msg.point_step, msg.row_step = 12, 12 * pts.shape[0]
    msg.is_dense = bool(np.isfinite(pts).all())
    data = array.array("B")
    data.frombytes(pts.tobytes())
    msg.data = data
    return msg


def odometry_pose(msg: Odometry) -> tuple[float, np.ndarray, np.ndarray]:
    """(stamp_s, position (3,), quaternion (x, y, z, w)) of the pose in msg.header.frame_id."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return stamp_to_s(msg.header.stamp), np.array([p.x, p.y, p.z]), np.array([q.x, q.y, q.z, q.w])


def heightmap_to_msg(elevation: np.ndarray, resolution_m: float, stamp_s: float,
                     variance: np.ndarray | None = None, confidence: np.ndarray | None = None,
                     frame_id: str = "map", origin_xy_m: tuple[float, float] = (0.0, 0.0)) -> HeightMap:
    """ctramp_msgs/HeightMap from [j, i] arrays (row 0 = y origin edge, so a plain reshape)."""
    h, w = elevation.shape
    msg = HeightMap()
    msg.header.frame_id = frame_id
    msg.header.stamp = s_to_stamp(stamp_s)
    msg.resolution = float(resolution_m)
    msg.width, msg.height = int(w), int(h)
    msg.origin.position.x, msg.origin.position.y = float(origin_xy_m[0]), float(origin_xy_m[1])
    msg.origin.orientation.w = 1.0
    msg.data = float32_array(elevation)
    if variance is not None:
        msg.variance = float32_array(variance)
    if confidence is not None:
        msg.confidence = float32_array(confidence)
    return msg


@dataclass
class HeightMapArrays:
    elevation: np.ndarray            # (height, width) float32, NaN unknown
    variance: np.ndarray | None
    confidence: np.ndarray | None
    resolution_m: float
    origin_xy_m: tuple[float, float]
    frame_id: str
    stamp_s: float


def heightmap_from_msg(msg: HeightMap) -> HeightMapArrays:
    h, w = int(msg.height), int(msg.width)

    def grid(values: array.array, name: str) -> np.ndarray | None:
        if len(values) == 0:
            return None
        if len(values) != h * w:
            raise ValueError(f"HeightMap.{name} has {len(values)} values, expected {h}x{w}")
        return np.frombuffer(values, dtype=np.float32).reshape(h, w).copy()

    elevation = grid(msg.data, "data")
    if elevation is None:
        elevation = np.empty((h, w), np.float32)
    return HeightMapArrays(elevation, grid(msg.variance, "variance"), grid(msg.confidence, "confidence"),
                           float(msg.resolution), (msg.origin.position.x, msg.origin.position.y),
                           msg.header.frame_id, stamp_to_s(msg.header.stamp))


def occupancy_grid_msg(values: np.ndarray, resolution_m: float, stamp_s: float, frame_id: str = "map",
                       origin_xy_m: tuple[float, float] = (0.0, 0.0)) -> OccupancyGrid:
    """nav_msgs/OccupancyGrid from an int8 [j, i] array."""
    h, w = values.shape
    msg = OccupancyGrid()
    msg.header.frame_id = frame_id
    msg.header.stamp = s_to_stamp(stamp_s)
    msg.info.map_load_time = msg.header.stamp
    msg.info.resolution = float(resolution_m)
    msg.info.width, msg.info.height = int(w), int(h)
    msg.info.origin.position.x, msg.info.origin.position.y = float(origin_xy_m[0]), float(origin_xy_m[1])
    msg.info.origin.orientation.w = 1.0
    data = array.array("b")
    data.frombytes(np.ascontiguousarray(values, dtype=np.int8).tobytes())
    msg.data = data
    return msg


def occupancy_grid_to_array(msg: OccupancyGrid) -> np.ndarray:
    h, w = int(msg.info.height), int(msg.info.width)
    if len(msg.data) != h * w:
        raise ValueError(f"OccupancyGrid has {len(msg.data)} cells, expected {h}x{w}")
    return np.frombuffer(msg.data, dtype=np.int8).reshape(h, w).copy()


def trajectory_msg(robot_id: str, stamps_s: np.ndarray, xyz: np.ndarray, frame_id: str = "map",
                   first_index: int = 0) -> Trajectory:
    """ctramp_msgs/Trajectory; header stamp = newest point (0 when empty)."""
    msg = Trajectory()
    msg.header.frame_id = frame_id
    msg.header.stamp = s_to_stamp(float(stamps_s[-1]) if len(stamps_s) else 0.0)
    msg.robot_id = robot_id
    msg.first_index = int(first_index)
    msg.stamps = float64_array(stamps_s)
    msg.x = float32_array(xyz[:, 0])
    msg.y = float32_array(xyz[:, 1])
    msg.z = float32_array(xyz[:, 2])
    return msg


def trajectory_from_msg(msg: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """(stamps (n,) float64, xy (n, 2) float32)."""
    stamps = np.frombuffer(msg.stamps, dtype=np.float64).copy()
    xy = np.stack([np.frombuffer(msg.x, dtype=np.float32), np.frombuffer(msg.y, dtype=np.float32)], axis=1)
    return stamps, xy
