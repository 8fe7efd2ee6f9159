"""The one message <-> numpy conversion module of the project (no Node, no rclpy.init).

Large arrays go into messages as array.array built from numpy bytes (rclpy copies those in
one memcpy; Python lists cost milliseconds) and come out with np.frombuffer.

Grid messages (HeightMap, OccupancyGrid) use the layout data[j * width + i], row 0 = the
y = origin edge, so arrays convert with a reshape, never a flip. Every argument after the
stamp is keyword-only, so call sites cannot swap frame_id, variance or origin.
"""
from __future__ import annotations

import array
import math
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from ctramp_msgs.msg import HeightMap, Trajectory
from geometry_msgs.msg import Pose, PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from sensor_msgs.msg import PointCloud2, PointField

HEIGHT_MAX_M = 1.0  # OccupancyGrid height encoding: value = round(100 * clip(h, 0, 1 m) / 1 m)

_FIELD_DTYPES = {
    PointField.INT8: "i1", PointField.UINT8: "u1", PointField.INT16: "i2", PointField.UINT16: "u2",
    PointField.INT32: "i4", PointField.UINT32: "u4", PointField.FLOAT32: "f4", PointField.FLOAT64: "f8",
}


def stamp_to_s(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def s_to_sec_nanosec(t_s: float) -> tuple[int, int]:
    """The (sec, nanosec) of a stamp at t_s seconds (nanosec rounded, always < 1e9)."""
    sec = math.floor(t_s)
    nsec = int(round((t_s - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return sec, nsec


def s_to_stamp(t_s: float) -> Time:
    sec, nsec = s_to_sec_nanosec(t_s)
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


def xyz_to_pointcloud2(points: np.ndarray, *, frame_id: str, stamp_s: float) -> PointCloud2:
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


def pose_msg(position: np.ndarray, quaternion_xyzw: np.ndarray) -> Pose:
    p = Pose()
    p.position.x, p.position.y, p.position.z = (float(v) for v in position[:3])
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (float(v) for v in quaternion_xyzw)
    return p


def pose_from_msg(pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), quaternion_xyzw (4,)) float64."""
    return (np.array([pose.position.x, pose.position.y, pose.position.z]),
            np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w]))


def pose_stamped_msg(position: np.ndarray, quaternion_xyzw: np.ndarray, *, frame_id: str,
                     stamp_s: float) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = s_to_stamp(stamp_s)
    msg.header.frame_id = frame_id
    msg.pose = pose_msg(position, quaternion_xyzw)
    return msg


def odometry_msg(position: np.ndarray, quaternion_xyzw: np.ndarray, linear_body: np.ndarray,
                 angular_body: np.ndarray, *, frame_id: str, child_frame_id: str, stamp_s: float) -> Odometry:
    """Odometry with the pose in frame_id and the twist in child_frame_id (REP-105)."""
    msg = Odometry()
    msg.header.stamp = s_to_stamp(stamp_s)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose = pose_msg(position, quaternion_xyzw)
    t = msg.twist.twist
    t.linear.x, t.linear.y, t.linear.z = (float(v) for v in linear_body)
    t.angular.x, t.angular.y, t.angular.z = (float(v) for v in angular_body)
    return msg


def path_msg(path_xy: np.ndarray, *, frame_id: str, stamp_s: float) -> Path:
    """nav_msgs/Path through (n, 2) map points, each pose heading along the path."""
    xy = np.asarray(path_xy, np.float64).reshape(-1, 2)
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = s_to_stamp(stamp_s)
    heading = np.arctan2(np.diff(xy[:, 1], append=xy[-1:, 1]), np.diff(xy[:, 0], append=xy[-1:, 0]))
    if len(xy) > 1:
        heading[-1] = heading[-2]
    for (x, y), a in zip(xy.tolist(), heading.tolist()):
        ps = PoseStamped()
        ps.header = msg.header
        ps.pose.position.x, ps.pose.position.y = x, y
        ps.pose.orientation.z, ps.pose.orientation.w = np.sin(a / 2), np.cos(a / 2)
        msg.poses.append(ps)
    return msg


def odometry_pose(msg: Odometry) -> tuple[float, np.ndarray, np.ndarray]:
    """(stamp_s, position (3,), quaternion (x, y, z, w)) of the pose in msg.header.frame_id."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return stamp_to_s(msg.header.stamp), np.array([p.x, p.y, p.z]), np.array([q.x, q.y, q.z, q.w])


def heightmap_to_msg(elevation: np.ndarray, resolution_m: float, stamp_s: float, *,
                     variance: np.ndarray | None = None, confidence: np.ndarray | None = None,
                     frame_id: str = "map", origin_xy_m: tuple[float, float] = (0.0, 0.0)) -> HeightMap:
    """ctramp_msgs/HeightMap from [j, i] arrays (row 0 = y origin edge, so a plain reshape)."""
    elevation = np.asarray(elevation)
    if elevation.ndim != 2:
        raise ValueError(f"elevation must be 2-D, got shape {elevation.shape}")
    for name, layer in (("variance", variance), ("confidence", confidence)):
        if layer is not None and np.shape(layer) != elevation.shape:
            raise ValueError(f"{name} shape {np.shape(layer)} != elevation shape {elevation.shape}")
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


def occupancy_grid_msg(values: np.ndarray, resolution_m: float, stamp_s: float, *, frame_id: str = "map",
                       origin_xy_m: tuple[float, float] = (0.0, 0.0)) -> OccupancyGrid:
    """nav_msgs/OccupancyGrid from an int8 [j, i] array (-1 unknown, 0..100)."""
    values = np.asarray(values)
    if values.ndim != 2:
        raise ValueError(f"values must be 2-D, got shape {values.shape}")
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


def trajectory_msg(robot_id: str, stamps_s: np.ndarray, xyz: np.ndarray, *, frame_id: str = "map",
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
