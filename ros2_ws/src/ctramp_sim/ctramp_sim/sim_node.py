"""ctramp-sim: steps the pybullet world and publishes clock, odometry, LiDAR and ground truth.

    ctramp-sim --ros-args -p num_robots:=2 -p seed:=3 -p real_time_factor:=1.0

Publishes
  /clock                    rosgraph_msgs/Clock      sim time, every tick (1 / odom_rate_hz of sim time)
  /robotN/odom              nav_msgs/Odometry        frame map, child robotN/base_link, every tick
  /robotN/points            sensor_msgs/PointCloud2  x, y, z float32 in frame robotN/lidar, sensor QoS
  /robotN/lidar_pose        geometry_msgs/PoseStamped  pose of robotN/lidar in map at the scan stamp
                                                     (true pose; there is no /tf), sensor QoS
  /world/ground_truth       ctramp_msgs/HeightMap    once, reliable + transient_local
Subscribes
  /robotN/cmd_vel           geometry_msgs/Twist      linear.x, angular.z; non-finite ignored,
                                                     out-of-range clamped (rate-limited warnings)

All stamps are sim time. robotN/lidar sits at JackalSpec.lidar_offset_m in robotN/base_link.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import PointCloud2

from ctramp_msgs.msg import HeightMap
from ctramp_sim import ros_conversions as conv
from ctramp_sim.jackal import JackalSpec
from ctramp_sim.lidar import LidarConfig
from ctramp_sim.odometry import OdometryNoise, OdometryNoiseConfig
from ctramp_sim.terrain import Terrain, TerrainConfig, generate_terrain, load_terrain
from ctramp_sim.traversability import contains, free_mask, largest_traversable_region, sample_points
from ctramp_sim.world import MAX_ROBOTS, PhysicsConfig, SimWorld
from ctramp_mapping.node_runtime import run_node

# name -> (default, description)
PARAMETERS: dict[str, tuple[object, str]] = {
    "seed": (0, "terrain and start-pose seed (used when terrain_file is empty)"),
    "terrain_file": ("", "terrain .png or .npy (with .json sidecar); empty = generate from seed"),
    "size_m": (30.0, "edge length of the generated world [m]"),
    "cells": (256, "cells per edge of the generated terrain"),
    "obstacle_density": (0.12, "fraction of generated cells that are obstacles"),
    "num_robots": (1, f"number of Jackals, 1..{MAX_ROBOTS}"),
    "start_poses": (None, "flat x, y, yaw per robot [m, m, rad] (doubles); unset = sample free starts"),
    "start_separation_m": (2.0, "minimum distance between sampled start poses [m]"),
    "lidar_channels": (16, "LiDAR channels over the vertical field of view"),
    "lidar_vertical_fov_deg": (30.0, "LiDAR vertical field of view, symmetric [deg]"),
    "lidar_horizontal_steps": (360, "LiDAR azimuth steps per revolution"),
    "lidar_rate_hz": (10.0, "LiDAR scan rate [Hz]"),
    "lidar_range_m": (12.0, "LiDAR maximum range [m]"),
    "lidar_noise_sigma_m": (0.01, "LiDAR Gaussian range noise [m]"),
    "lidar_threads": (2, "rayTestBatch threads (0 = Bullet decides)"),
    "physics_hz": (240.0, "physics step rate [Hz]"),
    "physics_substeps": (1, "Bullet sub-steps per physics step"),
    "real_time_factor": (1.0, "target sim/wall speed; 0 = as fast as possible"),
    "odom_rate_hz": (50.0, "odometry and /clock rate in sim time [Hz], >= 20"),
    "odom_position_sigma_m": (0.0, "odometry white position noise [m]"),
    "odom_yaw_sigma_rad": (0.0, "odometry white yaw noise [rad]"),
    "odom_drift_m_per_sqrt_m": (0.0, "odometry x/y random-walk drift [m per sqrt(m) travelled]"),
    "odom_yaw_drift_rad_per_sqrt_m": (0.0, "odometry yaw random-walk drift [rad per sqrt(m) travelled]"),
    "cmd_vel_timeout_s": (1.0, "stop a robot after this much sim time without cmd_vel; 0 = never"),
    "gui": (False, "open the pybullet GUI"),
}


class ParameterError(ValueError):
    def __init__(self, name: str, message: str) -> None:
        super().__init__(f"invalid parameter '{name}': {message}")
        self.name = name


def _require(ok: bool, name: str, message: str) -> None:
    if not ok:
        raise ParameterError(name, message)


@dataclass
class _RobotIo:
    name: str
    odom_pub: object
    points_pub: object
    pose_pub: object
    noise: OdometryNoise
    last_cmd_s: float = 0.0
    stopped: bool = True


class SimNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("ctramp_sim", **kwargs)
        for name, (default, text) in PARAMETERS.items():
            value = Parameter.Type.DOUBLE_ARRAY if default is None else default  # None: typed, no default
            self.declare_parameter(name, value, ParameterDescriptor(description=text))
        p = {name: self.get_parameter_or(name, Parameter(name, value=None)).value for name in PARAMETERS}
        self.terrain = self._make_terrain(p)
        starts = self._start_poses(p, self.terrain)
        self.lidar_cfg = self._lidar_config(p)
        _require(p["physics_hz"] > 0, "physics_hz", "must be > 0")
        _require(p["physics_substeps"] >= 1, "physics_substeps", "must be >= 1")
        _require(p["real_time_factor"] >= 0, "real_time_factor", "must be >= 0")
        _require(p["odom_rate_hz"] >= 20, "odom_rate_hz", "must be >= 20")
        _require(p["cmd_vel_timeout_s"] >= 0, "cmd_vel_timeout_s", "must be >= 0")
        for name in ("odom_position_sigma_m", "odom_yaw_sigma_rad", "odom_drift_m_per_sqrt_m",
                     "odom_yaw_drift_rad_per_sqrt_m"):
            _require(p[name] >= 0, name, "must be >= 0")
        self.spec = JackalSpec()
        self.world = SimWorld(self.terrain, starts, self.lidar_cfg, gui=bool(p["gui"]),
                              physics=PhysicsConfig(physics_hz=p["physics_hz"], substeps=p["physics_substeps"]),
                              spec=self.spec)
        self.tick_s = 1.0 / p["odom_rate_hz"]
        self.cmd_timeout_s = float(p["cmd_vel_timeout_s"])
        self.bad_cmd_count = 0
        self._next_tick_s = 0.0
        self._next_scan_s = 0.0
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", QoSProfile(depth=10))
        self.truth_pub = self.create_publisher(HeightMap, "/world/ground_truth", conv.LATCHED_MAP_QOS)
        self.robots: list[_RobotIo] = []
        for k in range(self.world.num_robots):
            name = f"robot{k + 1}"
            noise_cfg = OdometryNoiseConfig(p["odom_position_sigma_m"], p["odom_yaw_sigma_rad"], 0.0,
                                            p["odom_drift_m_per_sqrt_m"], p["odom_yaw_drift_rad_per_sqrt_m"],
                                            seed=int(p["seed"]) * 10 + k)
            self.robots.append(_RobotIo(
                name,
                self.create_publisher(Odometry, f"/{name}/odom", conv.SENSOR_QOS),
                self.create_publisher(PointCloud2, f"/{name}/points", conv.SENSOR_QOS),
                self.create_publisher(PoseStamped, f"/{name}/lidar_pose", conv.SENSOR_QOS),
                OdometryNoise(noise_cfg)))
            self.create_subscription(Twist, f"/{name}/cmd_vel", lambda msg, k=k: self._on_cmd_vel(k, msg), 10)
        self.truth_pub.publish(conv.heightmap_to_msg(self.terrain.heights, self.terrain.resolution_m, 0.0))
        rtf = float(p["real_time_factor"])
        self.rtf = rtf
        self._wall0: float | None = None
        period = self.tick_s / rtf if rtf > 0 else 0.001
        # A wall (steady) clock: with use_sim_time the node clock would wait on our own /clock.
        self._timer = self.create_timer(period, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"{self.world.num_robots} robot(s) on a {self.terrain.size_m:.1f} m terrain, "
                               f"starts {np.round(starts, 2).tolist()}, RTF target {rtf or 'max'}")

    # ------------------------------------------------------------- start-up
    def _make_terrain(self, p: dict) -> Terrain:
        if p["terrain_file"]:
            try:
                return load_terrain(p["terrain_file"])
            except (OSError, ValueError) as exc:
                raise ParameterError("terrain_file", f"cannot load {p['terrain_file']!r}: {exc}") from exc
        _require(p["size_m"] > 0, "size_m", f"must be > 0, got {p['size_m']}")
        _require(8 <= p["cells"] <= 4096, "cells", f"must be in 8..4096, got {p['cells']}")
        _require(0 <= p["obstacle_density"] < 1, "obstacle_density", "must be in [0, 1)")
        return generate_terrain(TerrainConfig(size_m=p["size_m"], cells=p["cells"],
                                              obstacle_density=p["obstacle_density"]), int(p["seed"]))

    def _start_poses(self, p: dict, terrain: Terrain) -> np.ndarray:
        n = p["num_robots"]
        _require(1 <= n <= MAX_ROBOTS, "num_robots", f"must be in 1..{MAX_ROBOTS}, got {n}")
        flat = [float(v) for v in (p["start_poses"] or [])]
        if not flat:
            rng = np.random.default_rng(int(p["seed"]))
            try:
                xy = sample_points(largest_traversable_region(terrain), n, p["start_separation_m"], rng,
                                   terrain.resolution_m)
            except ValueError as exc:
                raise ParameterError("num_robots", f"{n} robots do not fit in the free region: {exc}") from exc
            return np.column_stack([xy, rng.uniform(-np.pi, np.pi, n)])
        _require(len(flat) == 3 * n, "start_poses", f"needs 3 * num_robots = {3 * n} values, got {len(flat)}")
        starts = np.asarray(flat).reshape(n, 3)
        _require(bool(np.all(np.isfinite(starts))), "start_poses", "values must be finite")
        free = contains(free_mask(terrain), starts[:, :2], terrain.resolution_m)
        for k in np.flatnonzero(~free):
            raise ParameterError("start_poses", f"robot{k + 1} at ({starts[k, 0]:.2f}, {starts[k, 1]:.2f}) is "
                                                "inside or too close to an obstacle, or outside the world")
        return starts

    def _lidar_config(self, p: dict) -> LidarConfig:
        checks = {"lidar_channels": p["lidar_channels"] >= 1,
                  "lidar_horizontal_steps": p["lidar_horizontal_steps"] >= 1,
                  "lidar_vertical_fov_deg": 0 <= p["lidar_vertical_fov_deg"] < 180,
                  "lidar_rate_hz": p["lidar_rate_hz"] > 0,
                  "lidar_range_m": p["lidar_range_m"] > LidarConfig.min_range_m,
                  "lidar_noise_sigma_m": p["lidar_noise_sigma_m"] >= 0,
                  "lidar_threads": p["lidar_threads"] >= 0}
        for name, ok in checks.items():
            _require(ok, name, f"out of range: {p[name]}")
        _require(p["lidar_channels"] * p["lidar_horizontal_steps"] <= 16383 * 4, "lidar_horizontal_steps",
                 "too many rays per scan")
        return LidarConfig(channels=p["lidar_channels"], vertical_fov_deg=p["lidar_vertical_fov_deg"],
                           horizontal_steps=p["lidar_horizontal_steps"], rate_hz=p["lidar_rate_hz"],
                           max_range_m=p["lidar_range_m"], range_noise_sigma_m=p["lidar_noise_sigma_m"],
                           num_threads=p["lidar_threads"], seed=int(p["seed"]))

    # ------------------------------------------------------------- running
    def _on_cmd_vel(self, k: int, msg: Twist) -> None:
        v, w = msg.linear.x, msg.angular.z
        if not (np.isfinite(v) and np.isfinite(w)):
            self.bad_cmd_count += 1
            self.get_logger().warning(f"{self.robots[k].name}/cmd_vel ignored: non-finite ({v}, {w}) "
                                      f"[{self.bad_cmd_count} bad so far]", throttle_duration_sec=5.0)
            return
        applied = self.world.set_cmd_vel(k, v, w)
        if abs(applied[0] - v) > 1e-6 or abs(applied[1] - w) > 1e-6:
            self.bad_cmd_count += 1
            self.get_logger().warning(f"{self.robots[k].name}/cmd_vel ({v:.3g}, {w:.3g}) clamped to "
                                      f"({applied[0]:.3g}, {applied[1]:.3g}) [{self.bad_cmd_count} bad so far]",
                                      throttle_duration_sec=5.0)
        self.robots[k].last_cmd_s = self.world.sim_time_s
        self.robots[k].stopped = False

    MAX_CATCH_UP_TICKS = 5

    def _tick(self) -> None:
        """Locked to real time, step as many ticks as the wall clock asks for (a late timer or a
        slow LiDAR tick is caught up instead of lost); at most MAX_CATCH_UP_TICKS per call, and
        when even that cannot keep up the schedule is re-anchored rather than spiralling."""
        if self.rtf <= 0:
            self._step_one_tick()
            return
        now = time.monotonic()
        if self._wall0 is None:
            self._wall0 = now - self._next_tick_s / self.rtf
        target_s = (now - self._wall0) * self.rtf
        n = 0
        while self._next_tick_s + self.tick_s <= target_s + 1e-9 and n < self.MAX_CATCH_UP_TICKS:
            self._step_one_tick()
            n += 1
        if n == self.MAX_CATCH_UP_TICKS:
            self._wall0 = time.monotonic() - self._next_tick_s / self.rtf

    def _step_one_tick(self) -> None:
        self._next_tick_s += self.tick_s
        self.world.step_until(self._next_tick_s)
        now = self.world.sim_time_s
        stamp = conv.stamp_to_msg(now)
        self.clock_pub.publish(ClockMsg(clock=stamp))
        for k, io in enumerate(self.robots):
            if self.cmd_timeout_s > 0 and not io.stopped and now - io.last_cmd_s > self.cmd_timeout_s:
                self.world.set_cmd_vel(k, 0.0, 0.0)
                io.stopped = True
            odom = io.noise.apply(self.world.odometry(k))
            io.odom_pub.publish(conv.odometry_msg(now, "map", f"{io.name}/base_link", odom.pose.position,
                                                  odom.pose.quaternion_xyzw, odom.twist.linear_body,
                                                  odom.twist.angular_body))
        if now >= self._next_scan_s - 1e-9:
            self._next_scan_s += self.lidar_cfg.period_s
            for io, scan in zip(self.robots, self.world.scan_all()):
                io.points_pub.publish(conv.xyz_to_pointcloud2(scan.points_sensor, now, f"{io.name}/lidar"))
                io.pose_pub.publish(conv.pose_stamped_msg(now, "map", scan.sensor_position,
                                                          conv.rotation_to_quaternion(scan.sensor_rotation)))

    def destroy_node(self) -> None:
        self.world.close()
        super().destroy_node()



def main(args: list[str] | None = None) -> int:
    return run_node(SimNode, "ctramp-sim", args, config_errors=(ParameterError,))

if __name__ == "__main__":
    sys.exit(main())
