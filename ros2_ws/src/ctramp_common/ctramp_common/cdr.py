"""The serialised (CDR) bytes of the messages the sim sends every tick, for ``Publisher.publish(bytes)``.

rclpy's ``publish(msg)`` converts the Python message to a C message field by field (a Python
property call per field, a class-name check per nested message) and rmw then serialises that C
message: about three quarters of the CPU a nav_msgs/Odometry publish costs without subscribers,
besides building the message (benchmarks/bench_publish.py, docs/performance.md). ``publish(bytes)`` hands serialised bytes to rmw
(rcl_publish_serialized_message), which sends them as they are, on the same topic, type and QoS.

Each encoder writes exactly the bytes rclpy's ``serialize_message`` writes for the message
ctramp_common.conversions / tf_conversions builds from the same values (CDR, little endian, as
rmw_fastrtps sends it), except for alignment padding, which is zero here and whatever memory
held in rclpy's (no reader looks at it); the tests compare every field and every byte outside
the padding. A message is laid out once (frame ids, constant fields, zero covariances) in a
bytearray; each call packs only the fields that change into it and returns a copy, so a message
already handed to publish() is never changed. Not thread-safe: one encoder per publishing thread.
No rclpy import: plain struct and numpy.
"""
from __future__ import annotations

import struct
from typing import Sequence

import numpy as np

CDR_LE = b"\x00\x01\x00\x00"   # the encapsulation header: plain CDR, little endian, no options
_POINTFIELD_FLOAT32 = 7        # sensor_msgs/PointField.FLOAT32


def _floats(values: Sequence[float]) -> Sequence[float]:
    """Python floats of a numpy array (struct unpacks them ~3x faster than numpy scalars)."""
    return values.tolist() if isinstance(values, np.ndarray) else values


class _Slot:
    """Where a group of fields sits in a layout, and their struct format."""
    __slots__ = ("offset", "struct")

    def __init__(self, offset: int, fmt: struct.Struct) -> None:
        self.offset, self.struct = offset, fmt

    def pack_into(self, buf: bytearray, *values) -> None:
        self.struct.pack_into(buf, self.offset, *values)


class _Layout:
    """A message's CDR bytes, written field by field in the order of its definition: every
    primitive aligned to its own size, counted from the end of the encapsulation header."""

    def __init__(self) -> None:
        self.buf = bytearray(CDR_LE)

    def put(self, fmt: str, *values) -> _Slot:
        """Fields of one size (e.g. 'iI', '7d'), aligned to it; the values, or zeros to be set later."""
        packer = struct.Struct("<" + fmt)
        self.buf += bytes(-(len(self.buf) - len(CDR_LE)) % struct.calcsize("<" + fmt.lstrip("0123456789")[0]))
        slot = _Slot(len(self.buf), packer)
        self.buf += packer.pack(*values) if values else bytes(packer.size)
        return slot

    def string(self, text: str) -> None:
        data = text.encode() + b"\0"
        self.put("I", len(data))
        self.buf += data

    def header(self, frame_id: str) -> _Slot:
        """std_msgs/Header: the stamp's slot (sec, nanosec), then the frame id."""
        stamp = self.put("iI")
        self.string(frame_id)
        return stamp


class ClockCdr:
    """rosgraph_msgs/Clock."""

    def __init__(self) -> None:
        layout = _Layout()
        self._stamp, self._buf = layout.put("iI"), layout.buf

    def encode(self, sec: int, nanosec: int) -> bytes:
        self._stamp.pack_into(self._buf, sec, nanosec)
        return bytes(self._buf)


class OdometryCdr:
    """nav_msgs/Odometry with fixed frame ids and zero covariances, as conversions.odometry_msg."""

    def __init__(self, frame_id: str, child_frame_id: str) -> None:
        layout = _Layout()
        self._stamp = layout.header(frame_id)
        layout.string(child_frame_id)
        self._pose = layout.put("7d")     # position x, y, z, orientation x, y, z, w
        layout.put("36d")                 # pose covariance
        self._twist = layout.put("6d")    # linear x, y, z, angular x, y, z
        layout.put("36d")                 # twist covariance
        self._buf = layout.buf

    def encode(self, sec: int, nanosec: int, position: Sequence[float], quaternion_xyzw: Sequence[float],
               linear_body: Sequence[float], angular_body: Sequence[float]) -> bytes:
        buf = self._buf
        self._stamp.pack_into(buf, sec, nanosec)
        self._pose.pack_into(buf, *_floats(position[:3]), *_floats(quaternion_xyzw))
        self._twist.pack_into(buf, *_floats(linear_body), *_floats(angular_body))
        return bytes(buf)


class PoseStampedCdr:
    """geometry_msgs/PoseStamped with a fixed frame id, as conversions.pose_stamped_msg."""

    def __init__(self, frame_id: str) -> None:
        layout = _Layout()
        self._stamp = layout.header(frame_id)
        self._pose = layout.put("7d")
        self._buf = layout.buf

    def encode(self, sec: int, nanosec: int, position: Sequence[float], quaternion_xyzw: Sequence[float]) -> bytes:
        self._stamp.pack_into(self._buf, sec, nanosec)
        self._pose.pack_into(self._buf, *_floats(position[:3]), *_floats(quaternion_xyzw))
        return bytes(self._buf)


class PointCloud2Cdr:
    """sensor_msgs/PointCloud2 of float32 x, y, z with a fixed frame id, as conversions.xyz_to_pointcloud2
    (height 1, little endian, point_step 12, is_dense when every value is finite). The points are
    copied once, into the returned bytes."""

    def __init__(self, frame_id: str) -> None:
        layout = _Layout()
        self._stamp = layout.header(frame_id)
        layout.put("I", 1)                # height
        self._width = layout.put("I")
        layout.put("I", 3)                # fields: x, y, z
        for k, name in enumerate("xyz"):
            layout.string(name)
            layout.put("I", 4 * k)        # offset
            layout.put("B", _POINTFIELD_FLOAT32)
            layout.put("I", 1)            # count
        layout.put("?", False)            # is_bigendian
        layout.put("I", 12)               # point_step
        self._row_step = layout.put("I")
        self._data_len = layout.put("I")  # then the data, then is_dense
        self._buf = layout.buf

    def encode(self, sec: int, nanosec: int, points: np.ndarray) -> bytes:
        pts = np.ascontiguousarray(points, dtype="<f4").reshape(-1, 3)
        n = pts.shape[0]
        buf = self._buf
        self._stamp.pack_into(buf, sec, nanosec)
        self._width.pack_into(buf, n)
        self._row_step.pack_into(buf, 12 * n)
        self._data_len.pack_into(buf, 12 * n)
        return b"".join((buf, pts, b"\x01" if np.isfinite(pts).all() else b"\x00"))


class TFMessageCdr:
    """tf2_msgs/TFMessage of fixed (parent, child) edges, each identity at stamp 0 until set:
    the bytes of tf_conversions.TransformBatch's message after the same updates."""

    def __init__(self, edges: Sequence[tuple[str, str]]) -> None:
        layout = _Layout()
        layout.put("I", len(edges))
        self._stamps, self._translations, self._rotations = [], [], []
        for parent, child in edges:
            self._stamps.append(layout.header(parent))
            layout.string(child)
            self._translations.append(layout.put("3d"))
            self._rotations.append(layout.put("4d", 0.0, 0.0, 0.0, 1.0))
        self._buf = layout.buf

    def set(self, index: int, sec: int, nanosec: int, translation: Sequence[float] | None = None,
            quaternion_xyzw: Sequence[float] | None = None) -> None:
        """Edge ``index``'s stamp and, where given, its translation and rotation."""
        self._stamps[index].pack_into(self._buf, sec, nanosec)
        if translation is not None:
            self._translations[index].pack_into(self._buf, *_floats(translation))
        if quaternion_xyzw is not None:
            self._rotations[index].pack_into(self._buf, *_floats(quaternion_xyzw))

    def encode(self) -> bytes:
        return bytes(self._buf)
