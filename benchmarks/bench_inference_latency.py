#!/usr/bin/env python3
"""Latency from a peer trajectory arriving to /robot1/predicted_map published (target: <= 50 ms).

Starts the inference node as its own process (like run_stack.py does), gives it a 256 x 256
elevation map from a generated terrain (the left third observed), then sends growing peer
trajectory updates and times each publish -> predicted_map receipt on one clock.

    .venv/bin/python benchmarks/bench_inference_latency.py --model-dir models --runs 40
"""
from __future__ import annotations

import argparse
import array
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", "91")
ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model-dir", type=Path, default=ROOT / "models")
    ap.add_argument("--method", default="fill_residual")
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1_000_003)
    args = ap.parse_args()

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from ctramp_common.conversions import heightmap_to_msg
    from ctramp_common.qos import MAP_QOS
    from ctramp_msgs.msg import PeerTrajectoryUpdate, HeightMap
    from ctramp_sim.terrain import TerrainConfig, generate_terrain
    from nav_msgs.msg import OccupancyGrid

    terrain = generate_terrain(TerrainConfig(), seed=args.seed)
    observed = terrain.heights.astype(np.float32).copy()
    observed[:, 90:] = np.nan
    node_proc = subprocess.Popen(
        [sys.executable, "-m", "ctramp_inference.inference_node", "--ros-args", "-r", "__ns:=/robot1",
         "-p", "robot_id:=robot1", "-p", f"model_dir:={args.model_dir}", "-p", f"method:={args.method}",
         "-p", "min_period_s:=0.0", "-p", "peer_refresh_period_s:=0.0"],   # a full prediction per update
        start_new_session=True)
    rclpy.init()
    node = rclpy.create_node("bench_inference_latency")
    received: list[float] = []
    node.create_subscription(OccupancyGrid, "/robot1/predicted_map", lambda m: received.append(time.perf_counter()),
                             MAP_QOS)
    map_pub = node.create_publisher(HeightMap, "/robot1/elevation_map", MAP_QOS)
    peer_pub = node.create_publisher(PeerTrajectoryUpdate, "/robot1/peer_trajectories",
                                     QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
    map_pub.publish(heightmap_to_msg(observed, terrain.resolution_m, 0.0))
    deadline = time.monotonic() + 60
    while peer_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    # a peer driving a loop through the unobserved part of the map
    t = np.linspace(0, 2 * np.pi, 2000)
    xs, ys = (20 + 6 * np.cos(t)).astype(np.float32), (15 + 10 * np.sin(t)).astype(np.float32)
    latencies = []
    sent = 0
    for k in range(args.runs + 3):
        n_new = 40
        upd = PeerTrajectoryUpdate()
        upd.source_robot_id, upd.destination_robot_id = "robot2", "robot1"
        upd.sequence, upd.total_points, upd.full = k, sent + n_new, k == 0
        upd.segment.robot_id, upd.segment.first_index = "robot2", sent
        upd.segment.x = array.array("f", xs[sent:sent + n_new])
        upd.segment.y = array.array("f", ys[sent:sent + n_new])
        upd.segment.stamps = array.array("d", np.arange(sent, sent + n_new, dtype=np.float64) * 0.1)
        sent += n_new
        before = len(received)
        t0 = time.perf_counter()
        peer_pub.publish(upd)
        while len(received) == before and time.perf_counter() - t0 < 10:
            rclpy.spin_once(node, timeout_sec=0.005)
        if len(received) > before and k >= 3:  # the first ones warm up torch
            latencies.append((received[-1] - t0) * 1e3)
        end = time.perf_counter() + 0.2
        while time.perf_counter() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
    node_proc.send_signal(2)
    node_proc.wait(timeout=10)
    node.destroy_node()
    rclpy.shutdown()
    if not latencies:
        print("no prediction received")
        return 1
    lat = np.array(latencies)
    print(f"peer trajectory -> predicted_map, {len(lat)} runs, method {args.method}, 256x256 map: "
          f"median {np.median(lat):.1f} ms, p99 {np.percentile(lat, 99):.1f} ms, "
          f"min {lat.min():.1f} ms, max {lat.max():.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
