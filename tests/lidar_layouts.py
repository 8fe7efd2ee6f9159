"""PointCloud2 messages in the field layouts of real LiDAR drivers, of a scene with a known map.

Layouts (the bytes each driver puts in a message):
- ``velodyne``: velodyne_pointcloud's XYZIRT (x, y, z, intensity float32 at 0, 4, 8, 12; ring
  uint16 at 16; time float32 at 18; point_step 22), organized 16 rings x 900 columns, NaN x/y/z
  where a beam has no return (is_dense false);
- ``ouster``: ouster-ros's point (x, y, z float32 at 0, 4, 8, padding, intensity float32 at 16,
  t uint32 at 20, reflectivity uint16 at 24, ring uint16 at 26, ambient uint16 at 28, range
  uint32 [mm] at 32; point_step 48), organized 32 x 512, all-zero points where there is no return;
- ``padded``: an unorganized cloud (height 1) of returns only, pcl::PointXYZI's layout (x, y, z
  at 0, 4, 8, 4 padding bytes, intensity at 16, 12 padding bytes: point_step 32).

Scene (map frame, the stack's default 30 m map with its corner at the origin): flat ground at
z = 0, a box BOX (1 m high, an obstacle) and, beyond the map's edge, a 3 m wall at x = 32..33 m
whose returns fall outside the map. The robot stands still at ROBOT_XY_YAW, base_link BASE_Z_M
above the ground, the LiDAR at the mapping node's default offset (0, 0, 0.192) above base_link.
Each beam is cast analytically (nearest of ground, box and wall within 100 m) and gets up to
RANGE_NOISE_M of range noise.

Run as a script, it is the drivers: once every topic has a subscriber it publishes /<robot>/odom
(20 Hz) and, after a second of odometry alone (a driver's odometry runs before its LiDAR),
/<robot>/points (10 Hz, the odometry's stamp; ``padded`` robots send every EMPTY_SECTOR_EVERY-th
sweep empty, as a driver that publishes sweep sectors does for one that saw nothing), stamped
with the wall clock:

    python tests/lidar_layouts.py robot1:velodyne robot2:ouster robot3:padded --duration 30
"""
from __future__ import annotations

import argparse
import array
import signal
import sys
import time

import numpy as np
from nav_msgs.msg import Odometry
from sensor_msgs.msg import PointCloud2, PointField

LAYOUTS = ("velodyne", "ouster", "padded")
ROBOT_XY_YAW = (21.0, 14.0, 0.4)
BASE_Z_M = 0.1
LIDAR_OFFSET_Z_M = 0.192
BOX = ((16.0, 12.5, 0.0), (17.0, 14.5, 1.0))      # (min xyz, max xyz) in map
WALL = ((32.0, 0.0, 0.0), (33.0, 30.0, 3.0))      # beyond the map's edge (x = 30 m)
MAX_RANGE_M = 100.0
RANGE_NOISE_M = 0.004
EMPTY_SECTOR_EVERY = 10

_F32, _U16, _U32 = PointField.FLOAT32, PointField.UINT16, PointField.UINT32
# name -> (rings, columns, vertical field of view [deg], fields (name, offset, datatype), point_step)
SPECS = {
    "velodyne": (16, 900, (-15.0, 15.0), [("x", 0, _F32), ("y", 4, _F32), ("z", 8, _F32), ("intensity", 12, _F32),
                                          ("ring", 16, _U16), ("time", 18, _F32)], 22),
    "ouster": (32, 512, (-22.5, 22.5), [("x", 0, _F32), ("y", 4, _F32), ("z", 8, _F32), ("intensity", 16, _F32),
                                        ("t", 20, _U32), ("reflectivity", 24, _U16), ("ring", 26, _U16),
                                        ("ambient", 28, _U16), ("range", 32, _U32)], 48),
    "padded": (16, 900, (-15.0, 15.0), [("x", 0, _F32), ("y", 4, _F32), ("z", 8, _F32), ("intensity", 16, _F32)], 32),
}
_NUMPY = {_F32: "<f4", _U16: "<u2", _U32: "<u4"}


def lidar_pose() -> tuple[np.ndarray, np.ndarray]:
    """(rotation (3, 3), position (3,)) of the LiDAR in the map frame (axes parallel to base_link)."""
    x, y, yaw = ROBOT_XY_YAW
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return rot, np.array([x, y, BASE_Z_M + LIDAR_OFFSET_Z_M])


def _hit_box(origin: np.ndarray, dirs: np.ndarray, lo: tuple, hi: tuple) -> np.ndarray:
    """Ray parameter of the first hit of each ray with an axis-aligned box (inf: none)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (np.asarray(lo) - origin) / dirs
        t1 = (np.asarray(hi) - origin) / dirs
    near = np.nanmax(np.minimum(t0, t1), axis=1)
    far = np.nanmin(np.maximum(t0, t1), axis=1)
    return np.where((far >= near) & (near > 0), near, np.inf)


def cast(layout: str, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(points (rings, columns, 3) float32 in the LiDAR frame, NaN where no return; ring index)."""
    rings, cols, (lo_deg, hi_deg), _, _ = SPECS[layout]
    elev = np.deg2rad(np.linspace(lo_deg, hi_deg, rings))[:, None]
    azim = (2 * np.pi * np.arange(cols) / cols)[None, :]
    d_lidar = np.stack(np.broadcast_arrays(np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim),
                                           np.sin(elev)), axis=-1).reshape(-1, 3)
    rot, origin = lidar_pose()
    d_map = d_lidar @ rot.T
    with np.errstate(divide="ignore"):
        t_ground = np.where(d_map[:, 2] < 0, -origin[2] / d_map[:, 2], np.inf)
    t = np.minimum.reduce([t_ground, _hit_box(origin, d_map, *BOX), _hit_box(origin, d_map, *WALL)])
    hit = t <= MAX_RANGE_M
    t = np.where(hit, t + np.random.default_rng(seed).normal(0.0, RANGE_NOISE_M, t.shape), 0.0)
    pts = np.where(hit[:, None], d_lidar * t[:, None], np.nan).astype(np.float32)
    ring = np.broadcast_to(np.arange(rings)[:, None], (rings, cols))
    return pts.reshape(rings, cols, 3), ring


def cloud(layout: str, *, frame_id: str, stamp_s: float = 0.0, seed: int = 0, empty: bool = False) -> PointCloud2:
    """One sweep in the driver's layout (``empty``: a sector with nothing in it)."""
    rings, cols, _, fields, step = SPECS[layout]
    pts, ring = cast(layout, seed)
    dtype = np.dtype({"names": [f[0] for f in fields], "formats": [_NUMPY[f[2]] for f in fields],
                      "offsets": [f[1] for f in fields], "itemsize": step})
    rec = np.zeros((rings, cols), dtype)
    hit = np.isfinite(pts).all(axis=-1)
    for k, axis in enumerate("xyz"):
        rec[axis] = pts[..., k] if layout == "velodyne" else np.where(hit, pts[..., k], 0.0)  # ouster: 0 = none
    rec["intensity"] = np.where(hit, 40.0, 0.0)
    if layout == "velodyne":
        rec["ring"], rec["time"] = ring, np.linspace(0.0, 0.1, cols, dtype=np.float32)[None, :]
    elif layout == "ouster":
        rec["ring"], rec["t"] = ring, (np.arange(cols, dtype=np.uint32) * 195_312)[None, :]
        rec["range"] = np.where(hit, np.round(1000 * np.linalg.norm(np.nan_to_num(pts), axis=-1)), 0)
        rec["reflectivity"], rec["ambient"] = np.where(hit, 300, 0), 20
    msg = PointCloud2()
    msg.header.frame_id = frame_id
    sec = int(stamp_s)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, int(round((stamp_s - sec) * 1e9)) % 1_000_000_000
    msg.fields = [PointField(name=n, offset=o, datatype=t, count=1) for n, o, t in fields]
    msg.is_bigendian, msg.point_step = False, step
    if layout == "padded":                   # unorganized: the returns only, dense
        flat = rec.reshape(-1)[hit.reshape(-1)][: 0 if empty else None]
        msg.height, msg.width, msg.is_dense = 1, int(flat.shape[0]), True
        raw = flat.tobytes()
    else:
        msg.height, msg.width, msg.is_dense = rings, cols, False
        raw = rec.tobytes()
    msg.row_step = step * msg.width
    msg.data = array.array("B", raw)
    return msg


def odometry(robot: str, stamp_s: float) -> Odometry:
    from ctramp_common.conversions import odometry_msg

    x, y, yaw = ROBOT_XY_YAW
    return odometry_msg(np.array([x, y, BASE_Z_M]), np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)]),
                        np.zeros(3), np.zeros(3), frame_id="map", child_frame_id=f"{robot}/base_link",
                        stamp_s=stamp_s)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="publish odometry and LiDAR sweeps in real drivers' layouts")
    p.add_argument("robots", nargs="+", help="ROBOT:LAYOUT, layout one of " + ", ".join(LAYOUTS))
    p.add_argument("--duration", type=float, default=30.0, help="[s] then exit")
    args = p.parse_args(argv)
    pairs = [tuple(r.split(":", 1)) for r in args.robots]
    if any(len(pair) != 2 or pair[1] not in LAYOUTS for pair in pairs):
        p.error(f"give ROBOT:LAYOUT with a layout of {', '.join(LAYOUTS)}")

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from ctramp_common.qos import ODOM_QOS, SENSOR_QOS

    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    rclpy.init()
    node = rclpy.create_node("lidar_layouts")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    io = []
    for robot, layout in pairs:
        full, empty = cloud(layout, frame_id=f"{robot}/lidar"), cloud(layout, frame_id=f"{robot}/lidar", empty=True)
        io.append((robot, layout, full, empty, node.create_publisher(Odometry, f"/{robot}/odom", ODOM_QOS),
                   node.create_publisher(PointCloud2, f"/{robot}/points", SENSOR_QOS)))
    pubs = [pub for *_, odom_pub, points_pub in io for pub in (odom_pub, points_pub)]
    t_end, tick = time.monotonic() + args.duration, 0
    try:
        while not stop and time.monotonic() < t_end and not all(node.count_subscribers(q.topic_name) for q in pubs):
            executor.spin_once(timeout_sec=0.1)
        print(f"publishing {', '.join(f'{r}:{l}' for r, l, *_ in io)}", flush=True)
        while not stop and time.monotonic() < t_end:
            now = time.time()
            for robot, layout, full, empty, odom_pub, points_pub in io:
                odom = odometry(robot, now)
                odom_pub.publish(odom)
                if tick >= 20 and tick % 2 == 0:   # 10 Hz sweeps after 1 s, stamped as the odometry
                    sweep = empty if layout == "padded" and (tick // 2) % EMPTY_SECTOR_EVERY == 5 else full
                    sweep.header.stamp = odom.header.stamp
                    points_pub.publish(sweep)
            tick += 1
            executor.spin_once(timeout_sec=0.0)
            time.sleep(max(0.0, 0.05 - (time.time() - now)))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
