"""Write one environment's rosbag2 (MCAP, CDR) from numpy data, without rclpy.

Messages are built as rosbags typestore objects (numpy-backed arrays, so a 256 x 256 map
serialises in well under a millisecond) and CDR-serialised; the typestore's message
definitions go into the bag, so any rosbag2 / rosbags reader decodes it. Topic names and
types follow docs/dataset_format.md. MCAP chunks are zstd-compressed by default (a partial
elevation map is mostly NaN and compresses about 10x).
"""
from __future__ import annotations

from pathlib import Path
from types import TracebackType

import numpy as np
from rosbags.interfaces import (Connection, Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys.store import Typestore

from ctramp_common.bag_types import (HEIGHTMAP, OCCUPANCY_GRID, ODOMETRY, POINTCLOUD2,
                                          TRAJECTORY, ctramp_typestore)

ROSBAG2_VERSION = 9
STRING = "std_msgs/msg/String"
_ZERO = QosTime(0, 0)
_INFINITE = QosTime(2147483647, 4294967295)


def make_qos(*, reliable: bool, transient_local: bool, depth: int) -> Qos:
    """A rosbag2 offered-QoS entry (what the live publisher offers on that topic)."""
    return Qos(QosHistory.KEEP_LAST, depth,
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)


MAP_QOS = make_qos(reliable=True, transient_local=True, depth=1)
SENSOR_QOS = make_qos(reliable=False, transient_local=False, depth=5)
RELIABLE_QOS = make_qos(reliable=True, transient_local=False, depth=10)


def stamp_ns(stamp_s: float) -> int:
    return int(round(stamp_s * 1e9))


class MessageFactory:
    """Builds typestore message objects from numpy arrays (no serialisation)."""

    def __init__(self, typestore: Typestore) -> None:
        self.ts = typestore
        t = typestore.types
        self._Header = t["std_msgs/msg/Header"]
        self._Time = t["builtin_interfaces/msg/Time"]
        self._Pose = t["geometry_msgs/msg/Pose"]
        self._Point = t["geometry_msgs/msg/Point"]
        self._Quat = t["geometry_msgs/msg/Quaternion"]
        self._Vec3 = t["geometry_msgs/msg/Vector3"]
        self._Twist = t["geometry_msgs/msg/Twist"]
        self._PoseCov = t["geometry_msgs/msg/PoseWithCovariance"]
        self._TwistCov = t["geometry_msgs/msg/TwistWithCovariance"]
        self._Odom = t[ODOMETRY]
        self._HeightMap = t[HEIGHTMAP]
        self._Trajectory = t[TRAJECTORY]
        self._Cloud = t[POINTCLOUD2]
        self._Field = t["sensor_msgs/msg/PointField"]
        self._Grid = t[OCCUPANCY_GRID]
        self._GridInfo = t["nav_msgs/msg/MapMetaData"]

    def header(self, stamp_s: float, frame_id: str):
        ns = stamp_ns(stamp_s)
        return self._Header(stamp=self._Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                            frame_id=frame_id)

    def heightmap(self, heights: np.ndarray, resolution_m: float, stamp_s: float,
                  variance: np.ndarray | None = None, confidence: np.ndarray | None = None,
                  origin_xy: tuple[float, float] = (0.0, 0.0), frame_id: str = "map"):
        """heights[j, i] float (NaN unknown) -> ctramp_msgs/HeightMap (data[j * width + i])."""
        h = np.ascontiguousarray(heights, dtype=np.float32)
        rows, cols = h.shape
        empty = np.zeros(0, dtype=np.float32)
        origin = self._Pose(position=self._Point(x=float(origin_xy[0]), y=float(origin_xy[1]), z=0.0),
                            orientation=self._Quat(x=0.0, y=0.0, z=0.0, w=1.0))
        return self._HeightMap(
            header=self.header(stamp_s, frame_id), resolution=float(resolution_m),
            width=cols, height=rows, origin=origin, data=h.reshape(-1),
            variance=empty if variance is None else np.ascontiguousarray(variance, np.float32).reshape(-1),
            confidence=empty if confidence is None else np.ascontiguousarray(confidence, np.float32).reshape(-1))

    def occupancy_grid(self, grid: np.ndarray, resolution_m: float, stamp_s: float,
                       origin_xy: tuple[float, float] = (0.0, 0.0), frame_id: str = "map"):
        """grid[j, i] int8 (100 obstacle, 0 free, -1 unknown) -> nav_msgs/OccupancyGrid."""
        g = np.ascontiguousarray(grid, dtype=np.int8)
        rows, cols = g.shape
        header = self.header(stamp_s, frame_id)
        origin = self._Pose(position=self._Point(x=float(origin_xy[0]), y=float(origin_xy[1]), z=0.0),
                            orientation=self._Quat(x=0.0, y=0.0, z=0.0, w=1.0))
        info = self._GridInfo(map_load_time=header.stamp, resolution=float(resolution_m), width=cols,
                              height=rows, origin=origin)
        return self._Grid(header=header, info=info, data=g.reshape(-1))

    def trajectory(self, robot_id: str, stamps_s: np.ndarray, xy: np.ndarray,
                   z: np.ndarray | None = None, first_index: int = 0, frame_id: str = "map"):
        stamps = np.ascontiguousarray(stamps_s, dtype=np.float64).reshape(-1)
        xy = np.asarray(xy, dtype=np.float32).reshape(-1, 2)
        newest = float(stamps[-1]) if stamps.size else 0.0
        return self._Trajectory(
            header=self.header(newest, frame_id), robot_id=robot_id, first_index=int(first_index),
            stamps=stamps, x=np.ascontiguousarray(xy[:, 0]), y=np.ascontiguousarray(xy[:, 1]),
            z=np.zeros(0, np.float32) if z is None else np.ascontiguousarray(z, np.float32).reshape(-1))

    def odometry(self, robot_id: str, stamp_s: float, position_xyz, quat_xyzw,
                 linear_xyz=(0.0, 0.0, 0.0), angular_xyz=(0.0, 0.0, 0.0)):
        p, q = [float(v) for v in position_xyz], [float(v) for v in quat_xyzw]
        lin, ang = [float(v) for v in linear_xyz], [float(v) for v in angular_xyz]
        cov = np.zeros(36, dtype=np.float64)
        return self._Odom(
            header=self.header(stamp_s, "map"), child_frame_id=f"{robot_id}/base_link",
            pose=self._PoseCov(pose=self._Pose(position=self._Point(x=p[0], y=p[1], z=p[2]),
                                               orientation=self._Quat(x=q[0], y=q[1], z=q[2], w=q[3])),
                               covariance=cov),
            twist=self._TwistCov(twist=self._Twist(linear=self._Vec3(x=lin[0], y=lin[1], z=lin[2]),
                                                   angular=self._Vec3(x=ang[0], y=ang[1], z=ang[2])),
                                 covariance=cov))

    def pointcloud(self, points_xyz: np.ndarray, stamp_s: float, frame_id: str):
        """(N, 3) float32 points -> unorganised PointCloud2 with x, y, z float32 fields."""
        pts = np.ascontiguousarray(points_xyz, dtype=np.float32).reshape(-1, 3)
        fields = [self._Field(name=n, offset=4 * k, datatype=7, count=1) for k, n in enumerate("xyz")]
        return self._Cloud(header=self.header(stamp_s, frame_id), height=1, width=pts.shape[0],
                           fields=fields, is_bigendian=False, point_step=12,
                           row_step=12 * pts.shape[0], data=pts.view(np.uint8).reshape(-1),
                           is_dense=True)


class BagWriter:
    """A rosbag2 MCAP writer with connections created on first use of a topic.

    Use as a context manager: on a clean exit the bag is closed (metadata.yaml written); on an
    exception the storage is aborted and the exception propagates (callers delete the directory).
    """

    def __init__(self, path: Path | str, typestore: Typestore | None = None,
                 compress: bool = True) -> None:
        self.path = Path(path)
        self.typestore = typestore or ctramp_typestore()
        self.make = MessageFactory(self.typestore)
        self._writer = Writer(self.path, version=ROSBAG2_VERSION, storage_plugin=StoragePlugin.MCAP)
        if compress:
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._connections: dict[str, Connection] = {}
        self.message_count = 0
        self._open = False

    def open(self) -> "BagWriter":
        self._writer.open()
        self._open = True
        return self

    def close(self) -> None:
        if self._open:
            self._open = False
            self._writer.close()

    def abort(self) -> None:
        if self._open:
            self._open = False
            self._writer.abort()

    def __enter__(self) -> "BagWriter":
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> bool:
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False

    def set_custom_data(self, key: str, value: str) -> None:
        self._writer.set_custom_data(key, value)

    def connection(self, topic: str, msgtype: str, qos: Qos | None = None) -> Connection:
        conn = self._connections.get(topic)
        if conn is None:
            conn = self._writer.add_connection(
                topic, msgtype, typestore=self.typestore,
                offered_qos_profiles=[qos] if qos is not None else [])
            self._connections[topic] = conn
        return conn

    def write(self, topic: str, msgtype: str, msg: object, stamp_s: float, qos: Qos | None = None) -> None:
        conn = self.connection(topic, msgtype, qos)
        self._writer.write(conn, stamp_ns(stamp_s), self.typestore.serialize_cdr(msg, msgtype))
        self.message_count += 1

    def write_raw(self, conn: Connection, timestamp_ns: int, data: bytes | memoryview) -> None:
        self._writer.write(conn, timestamp_ns, data)
        self.message_count += 1

    # Topic-level helpers (docs/dataset_format.md)
    def write_heightmap(self, topic: str, heights: np.ndarray, resolution_m: float, stamp_s: float,
                        **kwargs) -> None:
        self.write(topic, HEIGHTMAP, self.make.heightmap(heights, resolution_m, stamp_s, **kwargs),
                   stamp_s, MAP_QOS)

    def write_occupancy_grid(self, topic: str, grid: np.ndarray, resolution_m: float, stamp_s: float) -> None:
        self.write(topic, OCCUPANCY_GRID, self.make.occupancy_grid(grid, resolution_m, stamp_s), stamp_s, MAP_QOS)

    def write_trajectory(self, topic: str, robot_id: str, stamps_s: np.ndarray, xy: np.ndarray,
                         stamp_s: float, z: np.ndarray | None = None) -> None:
        self.write(topic, TRAJECTORY, self.make.trajectory(robot_id, stamps_s, xy, z), stamp_s, RELIABLE_QOS)

    def write_odometry(self, topic: str, robot_id: str, stamp_s: float, position_xyz, quat_xyzw,
                       linear_xyz=(0.0, 0.0, 0.0), angular_xyz=(0.0, 0.0, 0.0)) -> None:
        self.write(topic, ODOMETRY, self.make.odometry(robot_id, stamp_s, position_xyz, quat_xyzw,
                                                       linear_xyz, angular_xyz), stamp_s, RELIABLE_QOS)

    def write_string(self, topic: str, text: str, stamp_s: float) -> None:
        """A std_msgs/String, latched (MAP_QOS): e.g. /world/config, the episode's world as JSON."""
        self.write(topic, STRING, self.typestore.types[STRING](data=text), stamp_s, MAP_QOS)

    def write_points(self, topic: str, points_xyz: np.ndarray, stamp_s: float, frame_id: str) -> None:
        self.write(topic, POINTCLOUD2, self.make.pointcloud(points_xyz, stamp_s, frame_id), stamp_s, SENSOR_QOS)
