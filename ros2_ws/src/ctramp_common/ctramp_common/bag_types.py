"""rosbags typestore: ROS 2 Jazzy standard types plus ctramp_msgs, registered from the .msg files.

The .msg files are looked up in the ament index of the environment (``<prefix>/share/ctramp_msgs/msg``
for every prefix in AMENT_PREFIX_PATH and the interpreter prefix, where ``tools/build_msgs.sh``
installs them) and, failing that, in the source tree next to this package. Registering from the
same text rclpy was generated from keeps the bag's embedded definitions and hashes identical to
the live stack's.
"""
from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

CTRAMP_PACKAGE = "ctramp_msgs"
CTRAMP_MESSAGES = ("HeightMap", "Trajectory", "PeerTrajectoryUpdate")

HEIGHTMAP = "ctramp_msgs/msg/HeightMap"
TRAJECTORY = "ctramp_msgs/msg/Trajectory"
PEER_UPDATE = "ctramp_msgs/msg/PeerTrajectoryUpdate"
ODOMETRY = "nav_msgs/msg/Odometry"
POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"


def _candidate_msg_dirs() -> list[Path]:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    dirs = [Path(p) / "share" / CTRAMP_PACKAGE / "msg" for p in prefixes]
    # Source tree: ros2_ws/src/ctramp_common/ctramp_common/bag_types.py -> ros2_ws/src/ctramp_msgs/msg
    dirs.append(Path(__file__).resolve().parents[2] / CTRAMP_PACKAGE / "msg")
    return dirs


def find_ctramp_msg_dir() -> Path:
    """The first directory holding all ctramp_msgs .msg files; FileNotFoundError names where it looked."""
    tried = _candidate_msg_dirs()
    for d in tried:
        if all((d / f"{name}.msg").is_file() for name in CTRAMP_MESSAGES):
            return d
    raise FileNotFoundError(
        "ctramp_msgs .msg files not found; looked in " + ", ".join(str(d) for d in tried))


def register_ctramp_msgs(typestore: Typestore, msg_dir: Path | None = None) -> Typestore:
    """Register every ctramp_msgs message into ``typestore`` (in place) and return it."""
    msg_dir = msg_dir or find_ctramp_msg_dir()
    types: dict = {}
    for name in CTRAMP_MESSAGES:
        text = (msg_dir / f"{name}.msg").read_text(encoding="utf8")
        types.update(get_types_from_msg(text, f"{CTRAMP_PACKAGE}/msg/{name}"))
    typestore.register(types)
    return typestore


@functools.lru_cache(maxsize=1)
def ctramp_typestore() -> Typestore:
    """The shared typestore (ROS2_JAZZY + ctramp_msgs); cached per process."""
    return register_ctramp_msgs(get_typestore(Stores.ROS2_JAZZY))


def _find_interface_file(msgtype: str) -> Path | None:
    """``pkg/msg/Name`` -> ``<prefix>/share/pkg/msg/Name.msg`` from the ament index, if installed."""
    pkg, _, name = msgtype.split("/")
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    for prefix in prefixes:
        path = Path(prefix) / "share" / pkg / "msg" / f"{name}.msg"
        if path.is_file():
            return path
    return None


def ensure_type(typestore: Typestore, msgtype: str) -> bool:
    """Make ``msgtype`` known to ``typestore``, registering its installed .msg (and the .msg files
    of the types it uses) on demand. False when a definition cannot be found."""
    if msgtype in typestore.fielddefs:
        return True
    pending, types = [msgtype], {}
    while pending:
        name = pending.pop()
        if name in typestore.fielddefs or name in types:
            continue
        path = _find_interface_file(name)
        if path is None:
            return False
        found = get_types_from_msg(path.read_text(encoding="utf8"), name)
        types.update(found)
        for _, fields in found.values():
            pending.extend(_referenced_types(desc) for _, desc in fields)
        pending = [p for p in pending if p]
    typestore.register(types)
    return msgtype in typestore.fielddefs


def _referenced_types(desc: tuple) -> str | None:
    """The message type a rosbags field description refers to (through arrays), else None."""
    kind, sub = desc
    if kind.name == "NAME":
        return sub
    if kind.name in ("ARRAY", "SEQUENCE"):
        return _referenced_types(sub[0])
    return None
