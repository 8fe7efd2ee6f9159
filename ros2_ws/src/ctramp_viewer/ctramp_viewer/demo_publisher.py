"""A synthetic stack for trying the viewer and for its tests and benchmark (no sim, no models).

    python -m ctramp_viewer.demo_publisher --robots 2 --rate 2 [--duration 30]

Publishes, on the stack's topics and QoS, what the page shows: per robot a growing
elevation_map (every map stamped with the wall clock at publication, so a page can measure
its latency), a predicted_heightmap with confidence, obstacles, trajectory, plan and
goal_status; globally /clock (sim time = wall time since start), /relay/diagnostics and, on
/diagnostics, a mapping node's status per robot (OK; WARN "waiting for points" for a robot
without maps). ``--no-map-for robot2`` leaves one robot without any map (the "no map yet" case).
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import OccupancyGrid, Path
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import String

from ctramp_common.conversions import (heightmap_to_msg, occupancy_grid_msg, path_msg, s_to_stamp,
                                       trajectory_msg)
from ctramp_common.node_runtime import run_node
from ctramp_common.qos import CLOCK_QOS, DIAGNOSTICS_QOS, MAP_QOS, STATUS_QOS, TRAJECTORY_QOS
from ctramp_msgs.msg import HeightMap, Trajectory

SIZE_M = 30.0


def demo_world(cells: int = 128, seed: int = 0) -> np.ndarray:
    """(cells, cells) heights [m]: smooth ground plus a few 0.7 m blocks."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:cells, 0:cells] / cells
    ground = 0.15 + 0.1 * np.sin(6 * xx + rng.uniform(0, 6)) * np.cos(5 * yy + rng.uniform(0, 6))
    block = max(2, cells // 16)
    for _ in range(8):
        i, j = rng.integers(block, cells - 2 * block, size=2)
        ground[j:j + int(rng.integers(block // 2, block * 3 // 2 + 1)),
               i:i + int(rng.integers(block // 2, block * 3 // 2 + 1))] += 0.7
    return ground.astype(np.float32)


def robot_path(k: int, t: float) -> np.ndarray:
    """(n, 2) positions [m] of robot k up to time t: a circle of its own around the centre."""
    s = np.arange(0.0, t + 1e-9, 0.5)
    radius, phase = 6.0 + 3.0 * k, 1.7 * k
    return np.stack([15 + radius * np.cos(phase + s / radius), 15 + radius * np.sin(phase + s / radius)], axis=1)


class DemoPublisher(Node):
    def __init__(self, robots: int = 2, rate_hz: float = 2.0, no_map_for: tuple[str, ...] = (),
                 cells: int = 128, clock_hz: float = 10.0, **kwargs) -> None:
        super().__init__("viewer_demo_publisher", **kwargs)
        self.cells = cells
        self.world = demo_world(cells)
        self.robots = [f"robot{k}" for k in range(1, robots + 1)]
        self.no_map_for = set(no_map_for)
        self.t0 = time.monotonic()
        self.pubs = {r: {name: self.create_publisher(t, f"/{r}/{name}", q) for name, t, q in (
            ("elevation_map", HeightMap, MAP_QOS), ("predicted_heightmap", HeightMap, MAP_QOS),
            ("obstacles", OccupancyGrid, MAP_QOS), ("trajectory", Trajectory, TRAJECTORY_QOS),
            ("plan", Path, MAP_QOS), ("goal_status", String, STATUS_QOS))} for r in self.robots}
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", CLOCK_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/relay/diagnostics", 10)
        self.health_pub = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.published = 0
        self.create_timer(1.0 / rate_hz, self.tick)
        self.create_timer(1.0 / clock_hz, lambda: self.clock_pub.publish(ClockMsg(clock=s_to_stamp(self.sim_s()))))

    def sim_s(self) -> float:
        return time.monotonic() - self.t0

    def tick(self) -> None:
        t = self.sim_s()
        cells = self.cells
        res = SIZE_M / cells
        yy, xx = (np.mgrid[0:cells, 0:cells] + 0.5) * res
        poses = {}
        for k, r in enumerate(self.robots):
            path = robot_path(k, 4.0 * t)
            poses[r] = path[-1]
            pubs = self.pubs[r]
            pubs["trajectory"].publish(trajectory_msg(r, np.linspace(0, t, len(path)),
                                                      np.column_stack([path, np.zeros(len(path))])))
            goal = path[-1] + 3.0
            pubs["plan"].publish(path_msg(np.linspace(path[-1], goal, 8), frame_id="map", stamp_s=t))
            pubs["goal_status"].publish(String(data=json.dumps({"goal_index": 0, "goal_xy": goal.tolist(),
                                                                "state": "active"})))
            if r in self.no_map_for:
                continue
            seen = np.zeros((cells, cells), bool)
            for x, y in path[::4]:
                seen |= (xx - x) ** 2 + (yy - y) ** 2 < 16.0
            elevation = np.where(seen, self.world, np.nan).astype(np.float32)
            ring = ~seen & ((xx - path[-1][0]) ** 2 + (yy - path[-1][1]) ** 2 < 64.0)
            predicted = np.where(seen | ring, self.world, np.nan).astype(np.float32)
            confidence = np.where(seen, 1.0, np.where(ring, 0.5, 0.0)).astype(np.float32)
            stamp = time.time()  # wall clock: lets a page measure publish -> display latency
            pubs["elevation_map"].publish(heightmap_to_msg(elevation, res, stamp,
                                                           variance=np.where(seen, 0.01, np.nan).astype(np.float32)))
            pubs["predicted_heightmap"].publish(heightmap_to_msg(predicted, res, stamp, confidence=confidence))
            obstacles = np.where(seen, np.where(self.world > 0.6, 100, 0), -1).astype(np.int8)
            pubs["obstacles"].publish(occupancy_grid_msg(obstacles, res, stamp))
        self.published += 1
        self.diag_pub.publish(self._diagnostics(poses))
        self.health_pub.publish(DiagnosticArray(status=[DiagnosticStatus(
            level=DiagnosticStatus.WARN if r in self.no_map_for else DiagnosticStatus.OK,
            name=f"/{r}/elevation_mapping: mapping", hardware_id=r,
            message="waiting for points" if r in self.no_map_for else "OK") for r in self.robots]))

    def _diagnostics(self, poses: dict[str, np.ndarray]) -> DiagnosticArray:
        out = DiagnosticArray()
        for a in self.robots:
            for b in self.robots:
                if a == b:
                    continue
                d = float(np.linalg.norm(poses[a] - poses[b]))
                values = {"in_range": str(d <= 10.0), "distance_m": f"{d:.3f}",
                          "bytes_sent_estimated": str(1200 * self.published),
                          "bytes_delivered_serialized": str(1100 * self.published),
                          "messages_delivered": str(self.published)}
                out.status.append(DiagnosticStatus(name=f"relay: {a} -> {b}", hardware_id=f"{a}->{b}",
                                                   values=[KeyValue(key=k, value=v) for k, v in values.items()]))
        return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="ctramp_viewer.demo_publisher", description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", type=int, default=2)
    ap.add_argument("--rate", type=float, default=2.0, help="map updates per second")
    ap.add_argument("--no-map-for", nargs="*", default=[], help="robots that publish no map at all")
    ap.add_argument("--cells", type=int, default=128, help="cells per map edge (the stack's maps: 256)")
    ap.add_argument("--clock-hz", type=float, default=10.0, help="/clock rate (the sim: 50 Hz)")
    args, ros_args = ap.parse_known_args(argv)
    return run_node(lambda: DemoPublisher(args.robots, args.rate, tuple(args.no_map_for), args.cells,
                                                  args.clock_hz),
                    "viewer-demo-publisher", ["demo", *ros_args])


if __name__ == "__main__":
    sys.exit(main())
