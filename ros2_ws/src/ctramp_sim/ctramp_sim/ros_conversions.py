"""Message <-> numpy helpers and QoS profiles shared by this package's nodes.

Generic on purpose (other packages import or copy it): no node state, no rclpy.init.
Large arrays go into messages through array.array (rclpy copies those in one memcpy;
Python lists cost milliseconds), and come out with np.frombuffer.

Grid messages (HeightMap, OccupancyGrid) use the project layout data[j * width + i],
row 0 = the y = origin edge, so arrays convert with a reshape, never a flip.
"""
from __future__ import annotations

import array
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2, PointField

from ctramp_msgs.msg import HeightMap

from ctramp_mapping.ros_conversions import float32_array  # one float32 packer for all packages

# Maps: late subscribers still get the last one (nav2's LatchedPublisherQoS).
LATCHED_MAP_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
SENSOR_QOS = qos_profile_sensor_data  # best effort, keep last 5
HEIGHT_MAX_M = 1.0  # OccupancyGrid height encoding: value = round(100 * clip(h, 0, 1 m) / 1 m)


# ----------------------------------------------------------------------- time
def stamp_to_msg(t_s: float) -> Time:
    sec = int(np.floor(t_s))
    nanosec = int(round((t_s - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Time(sec=sec, nanosec=nanosec)


def stamp_from_msg(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


# ----------------------------------------------------------------------- poses
def pose_msg(position: np.ndarray, quaternion_xyzw: np.ndarray) -> Pose:
    p = Pose()
    p.position.x, p.position.y, p.position.z = (float(v) for v in position[:3])
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (float(v) for v in quaternion_xyzw)
    return p


def pose_from_msg(pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), quaternion_xyzw (4,)) float64."""
    return (np.array([pose.position.x, pose.position.y, pose.position.z]),
            np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w]))


def pose_stamped_msg(stamp_s: float, frame_id: str, position: np.ndarray, quaternion_xyzw: np.ndarray) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp_to_msg(stamp_s)
    msg.header.frame_id = frame_id
    msg.pose = pose_msg(position, quaternion_xyzw)
    return msg


def rotation_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """(4,) xyzw unit quaternion of a (3, 3) rotation matrix (Shepperd's method)."""
    m = np.asarray(rotation, np.float64)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i], q[j], q[k] = 0.25 * s, (m[j, i] + m[i, j]) / s, (m[k, i] + m[i, k]) / s
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def odometry_msg(stamp_s: float, frame_id: str, child_frame_id: str, position: np.ndarray,
                 quaternion_xyzw: np.ndarray, linear_body: np.ndarray, angular_body: np.ndarray) -> Odometry:
    """Odometry with the pose in frame_id and the twist in child_frame_id (REP-105)."""
    msg = Odometry()
    msg.header.stamp = stamp_to_msg(stamp_s)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose = pose_msg(position, quaternion_xyzw)
    t = msg.twist.twist
    t.linear.x, t.linear.y, t.linear.z = (float(v) for v in linear_body)
    t.angular.x, t.angular.y, t.angular.z = (float(v) for v in angular_body)
    return msg


# ----------------------------------------------------------------------- point clouds
_XYZ_FIELDS = [PointField(name=n, offset=4 * k, datatype=PointField.FLOAT32, count=1) for k, n in enumerate("xyz")]


def xyz_to_pointcloud2(points: np.ndarray, stamp_s: float, frame_id: str) -> PointCloud2:
    """Unorganised cloud (height 1) of x, y, z float32, little-endian, dense."""
    pts = np.ascontiguousarray(points, dtype="<f4").reshape(-1, 3)
    msg = PointCloud2()
    msg.header.stamp = stamp_to_msg(stamp_s)
    msg.header.frame_id = frame_id
    msg.height, msg.width = 1, len(pts)
    msg.fields = list(_XYZ_FIELDS)
    msg.is_bigendian = False
    msg.point_step, msg.row_step = 12, 12 * len(pts)
    msg.is_dense = bool(np.all(np.isfinite(pts)))
    msg.data = array.array("B", pts.tobytes())
    return msg


def pointcloud2_to_xyz(msg: PointCloud2) -> np.ndarray:
    """(N, 3) float32 x, y, z from any cloud with float32 x/y/z fields (other fields skipped)."""
    offsets = {f.name: f.offset for f in msg.fields if f.datatype == PointField.FLOAT32}
    if not {"x", "y", "z"} <= offsets.keys():
        raise ValueError("PointCloud2 lacks float32 x, y, z fields")
    n = msg.width * msg.height
    if n == 0:
        return np.zeros((0, 3), np.float32)
    order = ">" if msg.is_bigendian else "<"
    dtype = np.dtype({"names": ["x", "y", "z"], "formats": [order + "f4"] * 3,
                      "offsets": [offsets["x"], offsets["y"], offsets["z"]], "itemsize": msg.point_step})
    buf = memoryview(msg.data).cast("B") if not isinstance(msg.data, (bytes, bytearray)) else msg.data
    if msg.height > 1 and msg.row_step != msg.width * msg.point_step:
        rows = np.frombuffer(buf, np.uint8).reshape(msg.height, msg.row_step)[:, : msg.width * msg.point_step]
        buf = np.ascontiguousarray(rows).tobytes()
    structured = np.frombuffer(buf, dtype, count=n)
    return np.stack([structured["x"], structured["y"], structured["z"]], axis=1).astype(np.float32)


# ----------------------------------------------------------------------- grids
@dataclass(frozen=True, eq=False)
class GridArrays:
    data: np.ndarray                 # (height, width) float32 [m], NaN = unknown
    variance: np.ndarray | None      # (height, width) float32 or None
    confidence: np.ndarray | None    # (height, width) float32 or None
    resolution_m: float
    origin_xy: tuple[float, float]
    stamp_s: float
    frame_id: str


def heightmap_to_msg(heights: np.ndarray, resolution_m: float, stamp_s: float, frame_id: str = "map",
                     variance: np.ndarray | None = None, confidence: np.ndarray | None = None,
                     origin_xy: tuple[float, float] = (0.0, 0.0)) -> HeightMap:
    """HeightMap from heights[j, i] (row 0 = y = origin edge)."""
    h = np.asarray(heights)
    if h.ndim != 2:
        raise ValueError("heights must be 2-D")
    for name, layer in (("variance", variance), ("confidence", confidence)):
        if layer is not None and np.shape(layer) != h.shape:
            raise ValueError(f"{name} shape {np.shape(layer)} != heights shape {h.shape}")
    msg = HeightMap()
    msg.header.stamp = stamp_to_msg(stamp_s)
    msg.header.frame_id = frame_id
    msg.resolution = float(resolution_m)
    msg.height, msg.width = h.shape
    msg.origin.position.x, msg.origin.position.y = float(origin_xy[0]), float(origin_xy[1])
    msg.origin.orientation.w = 1.0
    msg.data = float32_array(h)
    if variance is not None:
        msg.variance = float32_array(variance)
    if confidence is not None:
        msg.confidence = float32_array(confidence)
    return msg


def heightmap_from_msg(msg: HeightMap) -> GridArrays:
    shape = (msg.height, msg.width)
    n = msg.height * msg.width

    def layer(values, required: bool) -> np.ndarray | None:
        if len(values) == 0 and not required:
            return None
        if len(values) != n:
            raise ValueError(f"HeightMap layer has {len(values)} values, expected {n}")
        return np.frombuffer(values, np.float32).reshape(shape).copy() if isinstance(values, array.array) \
            else np.asarray(values, np.float32).reshape(shape)

    return GridArrays(layer(msg.data, True), layer(msg.variance, False), layer(msg.confidence, False),
                      float(msg.resolution), (msg.origin.position.x, msg.origin.position.y),
                      stamp_from_msg(msg.header.stamp), msg.header.frame_id)


def occupancy_to_msg(values: np.ndarray, resolution_m: float, stamp_s: float, frame_id: str = "map",
                     origin_xy: tuple[float, float] = (0.0, 0.0)) -> OccupancyGrid:
    """OccupancyGrid from int8 values[j, i] (-1 unknown, 0..100)."""
    v = np.asarray(values)
    if v.ndim != 2:
        raise ValueError("values must be 2-D")
    msg = OccupancyGrid()
    msg.header.stamp = stamp_to_msg(stamp_s)
    msg.header.frame_id = frame_id
    msg.info.map_load_time = msg.header.stamp
    msg.info.resolution = float(resolution_m)
    msg.info.height, msg.info.width = v.shape
    msg.info.origin.position.x, msg.info.origin.position.y = float(origin_xy[0]), float(origin_xy[1])
    msg.info.origin.orientation.w = 1.0
    data = array.array("b")
    data.frombytes(np.ascontiguousarray(v, np.int8).tobytes())
    msg.data = data
    return msg


def occupancy_from_msg(msg: OccupancyGrid) -> np.ndarray:
    """int8 values[j, i]."""
    shape = (msg.info.height, msg.info.width)
    data = msg.data
    if isinstance(data, array.array):
        return np.frombuffer(data, np.int8).reshape(shape).copy()
    return np.asarray(data, np.int8).reshape(shape)


def heights_to_occupancy(heights: np.ndarray, height_max_m: float = HEIGHT_MAX_M) -> np.ndarray:
    """int8 encoding round(100 * clip(h, 0, max) / max); NaN -> -1."""
    h = np.asarray(heights, np.float32)
    out = np.round(100.0 * np.clip(np.nan_to_num(h, nan=0.0), 0.0, height_max_m) / height_max_m).astype(np.int8)
    out[np.isnan(h)] = -1
    return out


def occupancy_to_heights(values: np.ndarray, height_max_m: float = HEIGHT_MAX_M) -> np.ndarray:
    """float32 heights from the occupancy encoding; -1 (or any negative) -> NaN."""
    v = np.asarray(values)
    h = v.astype(np.float32) * np.float32(height_max_m / 100.0)
    h[v < 0] = np.nan
    return h
