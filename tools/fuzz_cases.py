"""Malformed messages per message type, for tools/fuzz_topics.py (plain functions, no node).

``cases_for(msgtype, topic, now_s, rng)`` -> list of (case name, message). Every message is
wrong in one way a subscriber must survive: wrong sizes, zero and huge dimensions, NaN/inf,
unknown frames, stamps far in the past or future, wrong point_step / missing fields, and
trajectories with bad ids and lengths. Dimensions are huge in the header only (the payload stays
small), so the fuzzer never floods memory: a subscriber that trusts width * height is the bug.
"""
from __future__ import annotations

import array
from typing import Any, Callable

import numpy as np

from ctramp_common.conversions import s_to_stamp

HUGE = 2**31 - 1
FUTURE_AHEAD_S = 1.0e6   # "stamp future": 11.6 days ahead of the stack's clock (int32 seconds stay valid)


def _f32(values) -> array.array:
    return array.array("f", np.asarray(values, np.float32).tobytes())


def _f64(values) -> array.array:
    return array.array("d", np.asarray(values, np.float64).tobytes())


def _header(msg: Any, frame: str, stamp_s: float) -> Any:
    msg.header.frame_id = frame
    msg.header.stamp = s_to_stamp(max(stamp_s, 0.0))
    return msg


def _robot(topic: str) -> str:
    parts = topic.strip("/").split("/")
    return parts[0] if len(parts) > 1 else "robot1"


def pointcloud_cases(topic: str, now_s: float, rng: np.random.Generator) -> list[tuple[str, Any]]:
    from ctramp_common.conversions import xyz_to_pointcloud2
    from sensor_msgs.msg import PointField

    frame = f"{_robot(topic)}/lidar"
    pts = rng.uniform(-5, 5, (64, 3))

    def cloud(points=pts, stamp=now_s, frame_id=frame):
        return xyz_to_pointcloud2(points, frame_id=frame_id, stamp_s=stamp)

    def edit(fn: Callable[[Any], None], base=None) -> Any:
        msg = base if base is not None else cloud()
        fn(msg)
        return msg

    return [
        ("short data", edit(lambda m: setattr(m, "data", m.data[: len(m.data) // 2 + 1]))),
        ("zero width", edit(lambda m: (setattr(m, "width", 0), setattr(m, "row_step", 0)))),
        ("huge width", edit(lambda m: (setattr(m, "width", HUGE), setattr(m, "row_step", HUGE)))),
        ("huge height", edit(lambda m: setattr(m, "height", HUGE))),
        ("nan points", cloud(np.full((64, 3), np.nan))),
        ("inf points", cloud(np.where(rng.random((64, 3)) < 0.5, np.inf, -np.inf))),
        ("huge coordinates", cloud(np.full((64, 3), 3.0e38))),
        ("unknown frame", cloud(frame_id="nowhere/lidar")),
        ("empty frame", cloud(frame_id="")),
        ("stamp past", cloud(stamp=0.0)),
        ("stamp future", cloud(stamp=now_s + FUTURE_AHEAD_S)),
        ("point_step 8", edit(lambda m: setattr(m, "point_step", 8))),
        ("point_step 0", edit(lambda m: setattr(m, "point_step", 0))),
        ("point_step huge", edit(lambda m: setattr(m, "point_step", HUGE))),
        ("missing z field", edit(lambda m: setattr(m, "fields", list(m.fields)[:2]))),
        ("no fields", edit(lambda m: setattr(m, "fields", []))),
        ("field offset beyond point", edit(lambda m: setattr(m.fields[2], "offset", 4000))),
        ("field datatype int8", edit(lambda m: setattr(m.fields[0], "datatype", PointField.INT8))),
        ("field datatype invalid", edit(lambda m: setattr(m.fields[1], "datatype", 99))),
        ("big endian", edit(lambda m: setattr(m, "is_bigendian", True))),
        ("row_step mismatch", edit(lambda m: setattr(m, "row_step", 7))),
    ]


def odometry_cases(topic: str, now_s: float, rng: np.random.Generator) -> list[tuple[str, Any]]:
    from nav_msgs.msg import Odometry

    def odom(x=5.0, q=(0.0, 0.0, 0.0, 1.0), frame="map", stamp=now_s) -> Odometry:
        msg = _header(Odometry(), frame, stamp)
        msg.child_frame_id = f"{_robot(topic)}/base_link"
        p = msg.pose.pose
        p.position.x, p.position.y, p.position.z = x, x, 0.0
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q
        return msg

    return [
        ("nan position", odom(x=float("nan"))),
        ("inf position", odom(x=float("inf"))),
        ("huge position", odom(x=1.0e30)),
        ("zero quaternion", odom(q=(0.0, 0.0, 0.0, 0.0))),
        ("nan quaternion", odom(q=(float("nan"),) * 4)),
        ("unnormalised quaternion", odom(q=(3.0, 0.0, 0.0, 3.0))),
        ("unknown frame", odom(frame="robot9/odom")),
        ("empty frame", odom(frame="")),
        ("stamp past", odom(stamp=0.0)),
        ("stamp future", odom(stamp=now_s + FUTURE_AHEAD_S)),
    ]


def _grid_cases(make: Callable[..., Any], data_attr: str, bad_value: float | None,
                now_s: float) -> list[tuple[str, Any]]:
    def edit(fn: Callable[[Any], None]) -> Any:
        msg = make()
        fn(msg)
        return msg

    info = (lambda m: m.info) if data_attr == "occupancy" else (lambda m: m)
    field = "data"
    out = [
        ("data shorter than width*height", edit(lambda m: setattr(m, field, m.data[:10]))),
        ("zero dimensions", edit(lambda m: (setattr(info(m), "width", 0), setattr(info(m), "height", 0)))),
        ("huge dimensions", edit(lambda m: (setattr(info(m), "width", HUGE), setattr(info(m), "height", HUGE)))),
        ("zero resolution", edit(lambda m: setattr(info(m), "resolution", 0.0))),
        ("negative resolution", edit(lambda m: setattr(info(m), "resolution", -0.1))),
        ("nan resolution", edit(lambda m: setattr(info(m), "resolution", float("nan")))),
        ("inf resolution", edit(lambda m: setattr(info(m), "resolution", float("inf")))),
        ("nan origin", edit(lambda m: setattr(info(m).origin.position, "x", float("nan")))),
        ("unknown frame", edit(lambda m: setattr(m.header, "frame_id", "elsewhere"))),
        ("stamp past", edit(lambda m: setattr(m.header, "stamp", s_to_stamp(0.0)))),
        ("stamp future", edit(lambda m: setattr(m.header, "stamp", s_to_stamp(now_s + FUTURE_AHEAD_S)))),
    ]
    if bad_value is not None:
        out.append(("inf values", edit(lambda m: setattr(m, field, _f32(np.full(len(m.data), bad_value))))))
        out.append(("variance wrong length", edit(lambda m: setattr(m, "variance", _f32(np.ones(7))))))
        out.append(("confidence nan", edit(lambda m: setattr(m, "confidence", _f32(np.full(len(m.data), np.nan))))))
    else:
        out.append(("values out of range", edit(lambda m: setattr(m, "data", array.array("b", [-128, 127] * (len(m.data) // 2))))))
    return out


def occupancy_cases(topic: str, now_s: float, rng: np.random.Generator) -> list[tuple[str, Any]]:
    from ctramp_common.conversions import occupancy_grid_msg

    return _grid_cases(lambda: occupancy_grid_msg(np.zeros((40, 40), np.int8), 0.1, now_s), "occupancy", None, now_s)


def heightmap_cases(topic: str, now_s: float, rng: np.random.Generator) -> list[tuple[str, Any]]:
    from ctramp_common.conversions import heightmap_to_msg

    def make():
        return heightmap_to_msg(rng.uniform(0, 0.3, (40, 40)).astype(np.float32), 0.1, now_s,
                                variance=np.full((40, 40), 0.01, np.float32))
    return _grid_cases(make, "heightmap", float("inf"), now_s)


def _traj_fields(msg: Any, n: int, x: float = 1.0) -> Any:
    k = np.arange(n, dtype=np.float64)
    msg.stamps, msg.x, msg.y, msg.z = _f64(k * 0.1), _f32(x + 0.1 * k), _f32(0.1 * k), _f32(np.zeros(n))
    return msg


def trajectory_cases(topic: str, now_s: float, rng: np.random.Generator) -> list[tuple[str, Any]]:
    from ctramp_msgs.msg import Trajectory

    rid = _robot(topic)

    def traj(n=20, robot_id=rid, first_index=0, frame="map") -> Any:
        return _traj_fields(_header(Trajectory(robot_id=robot_id, first_index=first_index), frame, now_s), n)

    def edit(fn: Callable[[Any], None], base=None) -> Any:
        msg = base if base is not None else traj()
        fn(msg)
        return msg

    return [
        ("bad robot id", traj(robot_id="robot99")),
        ("robot id with slash", traj(robot_id="../robot1")),
        ("empty", traj(n=0)),
        ("length mismatch x/y", edit(lambda m: setattr(m, "y", m.y[:5]))),
        ("length mismatch stamps", edit(lambda m: setattr(m, "stamps", m.stamps[:3]))),
        ("length mismatch z", edit(lambda m: setattr(m, "z", m.z[:1]))),
        ("absurd length", traj(n=100_001)),
        ("huge first_index", traj(first_index=2**32 - 1)),
        ("gap first_index", traj(first_index=50_000)),
        ("nan points", edit(lambda m: setattr(m, "x", _f32(np.full(len(m.x), np.nan))))),
        ("inf stamps", edit(lambda m: setattr(m, "stamps", _f64(np.full(len(m.stamps), np.inf))))),
        ("unknown frame", traj(frame="elsewhere")),
    ]


def peer_update_cases(topic: str, now_s: float, rng: np.random.Generator) -> list[tuple[str, Any]]:
    from ctramp_msgs.msg import PeerTrajectoryUpdate

    dst = _robot(topic)
    src = "robot2" if dst != "robot2" else "robot1"

    def update(source=src, destination=dst, n=20, total=None, first_index=0, seg_id=None) -> Any:
        msg = _header(PeerTrajectoryUpdate(source_robot_id=source, destination_robot_id=destination), "map", now_s)
        msg.sequence = int(rng.integers(0, 2**62))
        msg.total_points = n + first_index if total is None else total
        msg.full = first_index == 0
        msg.segment.robot_id = source if seg_id is None else seg_id
        msg.segment.first_index = first_index
        _traj_fields(msg.segment, n, x=-1000.0)
        return msg

    def edit(fn: Callable[[Any], None]) -> Any:
        msg = update()
        fn(msg)
        return msg

    return [
        ("empty source id", update(source="")),
        ("self as source", update(source=dst)),
        ("wrong destination", update(destination="robot42")),
        ("segment id mismatch", update(seg_id="robot77")),
        ("total below segment end", update(total=3)),
        ("absurd total", update(total=2**32 - 1)),
        ("absurd length", update(n=100_001)),
        ("empty segment", update(n=0)),
        ("huge first_index", update(first_index=2**32 - 30)),
        ("length mismatch", edit(lambda m: setattr(m.segment, "y", m.segment.y[:4]))),
        ("nan points", edit(lambda m: setattr(m.segment, "y", _f32(np.full(20, np.nan))))),
        ("inf stamps", edit(lambda m: setattr(m.segment, "stamps", _f64(np.full(20, -np.inf))))),
    ]


def twist_cases(topic: str, now_s: float, rng: np.random.Generator) -> list[tuple[str, Any]]:
    from geometry_msgs.msg import Twist

    def twist(v: float, w: float) -> Twist:
        msg = Twist()
        msg.linear.x, msg.angular.z = v, w
        return msg

    return [("nan", twist(float("nan"), float("nan"))), ("inf", twist(float("inf"), float("-inf"))),
            ("huge", twist(1.0e30, -1.0e30))]


def string_cases(topic: str, now_s: float, rng: np.random.Generator) -> list[tuple[str, Any]]:
    from std_msgs.msg import String

    return [("unknown id", String(data="robot99")), ("empty", String(data="")),
            ("huge", String(data="x" * 100_000)), ("control characters", String(data="\x00\x1b[2J"))]


def tf_cases(topic: str, now_s: float, rng: np.random.Generator) -> list[tuple[str, Any]]:
    """/tf and /tf_static: bad values on a robot's own edges, unknown frames, many transforms."""
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    def tf(parent="robot1/base_link", child="robot1/lidar", t=(0.0, 0.0, 0.2), q=(0.0, 0.0, 0.0, 1.0),
           stamp=now_s) -> TFMessage:
        msg = TransformStamped()
        _header(msg, parent, stamp)
        msg.child_frame_id = child
        tr, rot = msg.transform.translation, msg.transform.rotation
        tr.x, tr.y, tr.z = t
        rot.x, rot.y, rot.z, rot.w = q
        return TFMessage(transforms=[msg])

    nan, inf = float("nan"), float("inf")
    many = TFMessage(transforms=[tf(f"frame{k}", f"child{k}").transforms[0] for k in range(500)])
    return [("nan translation", tf(t=(nan, 0.0, 0.2))), ("inf translation", tf(t=(inf, 0.0, 0.2))),
            ("nan quaternion", tf(q=(0.0, nan, 0.0, 1.0))), ("zero quaternion", tf(q=(0.0, 0.0, 0.0, 0.0))),
            ("non-unit quaternion", tf(q=(0.0, 0.0, 0.0, 2.0))), ("huge translation", tf(t=(1.0e30, 0.0, 0.0))),
            ("far mount", tf(t=(100.0, 0.0, 0.2))), ("unknown robot", tf("robot99/base_link", "robot99/lidar")),
            ("empty frames", tf("", "")), ("stamp future", tf(stamp=now_s + FUTURE_AHEAD_S)),
            ("odom edge nan", tf("map", "robot1/odom", t=(nan, nan, nan))), ("many transforms", many)]


GENERATORS: dict[str, Callable[[str, float, np.random.Generator], list[tuple[str, Any]]]] = {
    "sensor_msgs/msg/PointCloud2": pointcloud_cases,
    "nav_msgs/msg/Odometry": odometry_cases,
    "nav_msgs/msg/OccupancyGrid": occupancy_cases,
    "ctramp_msgs/msg/HeightMap": heightmap_cases,
    "ctramp_msgs/msg/Trajectory": trajectory_cases,
    "ctramp_msgs/msg/PeerTrajectoryUpdate": peer_update_cases,
    "geometry_msgs/msg/Twist": twist_cases,
    "std_msgs/msg/String": string_cases,
    "tf2_msgs/msg/TFMessage": tf_cases,
}


def cases_for(msgtype: str, topic: str, now_s: float, rng: np.random.Generator) -> list[tuple[str, Any]]:
    gen = GENERATORS.get(msgtype)
    return [] if gen is None else gen(topic, now_s, rng)
