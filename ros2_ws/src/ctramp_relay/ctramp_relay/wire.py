"""Message sizes on the wire, without rclpy.

``peer_update_bytes`` is the exact CDR (XCDR1, little endian) size of a
ctramp_msgs/PeerTrajectoryUpdate as ``rclpy.serialization.serialize_message``
produces it, 4-byte encapsulation header included; a test checks it against
the real serializer. The core uses it for the bandwidth budget and for the
bytes of messages the simulated radio drops (which the node never serializes).

``heightmap_bytes`` is the size of the ctramp_msgs/HeightMap a map-sharing
system would send instead. The comparison the relay reports: every tick on
which a link transmits trajectory points, a map-sharing team would have sent
the source's whole heightmap once (maps do not diff as cheaply as an
append-only trajectory). With the default 256 x 256 float32 grid and one layer
that is 262,248 bytes a send, against 16 bytes a trajectory point (stamp, x, y;
20 with z) plus about 110 bytes of message overhead.
"""
from __future__ import annotations

_ENCAPSULATION_BYTES = 4


class _CdrSize:
    """Running CDR offset with natural alignment (relative to the payload start)."""

    def __init__(self) -> None:
        self.offset = 0

    def _align(self, n: int) -> None:
        self.offset += (-self.offset) % n

    def primitive(self, size: int) -> None:
        self._align(size)
        self.offset += size

    def string(self, text: str) -> None:
        self.primitive(4)
        self.offset += len(text.encode("utf-8")) + 1  # terminating NUL

    def sequence(self, count: int, element_size: int) -> None:
        self.primitive(4)
        # Fast CDR aligns to the element type even for an empty sequence.
        self._align(element_size)
        self.offset += count * element_size

    def header(self, frame_id: str) -> None:
        self.primitive(4)  # builtin_interfaces/Time.sec
        self.primitive(4)  # nanosec
        self.string(frame_id)


def peer_update_bytes(
    n_points: int,
    has_z: bool,
    source_robot_id: str,
    destination_robot_id: str,
    frame_id: str = "map",
    has_stamps: bool = True,
) -> int:
    """Serialized size in bytes of one PeerTrajectoryUpdate carrying n_points."""
    c = _CdrSize()
    c.header(frame_id)
    c.string(source_robot_id)
    c.string(destination_robot_id)
    c.primitive(8)  # sequence
    c.primitive(4)  # total_points
    c.primitive(1)  # full
    c.header(frame_id)  # segment.header
    c.string(source_robot_id)  # segment.robot_id
    c.primitive(4)  # segment.first_index
    c.sequence(n_points if has_stamps else 0, 8)
    c.sequence(n_points, 4)
    c.sequence(n_points, 4)
    c.sequence(n_points if has_z else 0, 4)
    return _ENCAPSULATION_BYTES + c.offset


# Marginal bytes per point: stamp (8) + x, y (4 each) [+ z (4)].
POINT_BYTES_XY = 16
POINT_BYTES_XYZ = 20


def heightmap_bytes(width_cells: int, height_cells: int, layers: int = 1, frame_id: str = "map") -> int:
    """Serialized size in bytes of a ctramp_msgs/HeightMap with ``layers`` of the
    three float32 layers (data, variance, confidence) filled, the rest empty."""
    if not 1 <= layers <= 3:
        raise ValueError(f"layers must be 1..3, got {layers}")
    cells = width_cells * height_cells
    c = _CdrSize()
    c.header(frame_id)
    c.primitive(4)  # resolution
    c.primitive(4)  # width
    c.primitive(4)  # height
    for _ in range(7):  # geometry_msgs/Pose: 3 + 4 float64
        c.primitive(8)
    for k in range(3):
        c.sequence(cells if k < layers else 0, 4)
    return _ENCAPSULATION_BYTES + c.offset
