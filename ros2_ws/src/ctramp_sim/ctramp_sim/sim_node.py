"""ctramp-sim: steps the pybullet world and publishes clock, odometry, LiDAR and ground truth.

    ctramp-sim --ros-args -p num_robots:=2 -p seed:=3 -p real_time_factor:=1.0

Publishes
  /clock                    rosgraph_msgs/Clock      sim time, every tick (1 / odom_rate_hz of sim time)
  /robotN/odom              nav_msgs/Odometry        frame map, child robotN/base_link, every tick, reliable (ODOM_QOS)
  /robotN/points            sensor_msgs/PointCloud2  x, y, z float32 in frame robotN/lidar, sensor QoS
  /robotN/lidar_pose        geometry_msgs/PoseStamped  pose of robotN/lidar in map at the scan stamp
                                                     (true pose, as /tf gives it), sensor QoS
  /tf                       tf2_msgs/TFMessage       every tick, one message for all robots: map -> robotN/odom
                                                     -> robotN/base_link, stamped as the tick's odometry (TF_QOS)
  /tf_static                tf2_msgs/TFMessage       once, every robot's robotN/base_link -> robotN/lidar (TF_STATIC_QOS)
  /world/ground_truth       ctramp_msgs/HeightMap    once, reliable + transient_local
  /diagnostics              diagnostic_msgs/DiagnosticArray  1 Hz (wall), sim time, RTF reached, time given up
Subscribes
  /robotN/cmd_vel           geometry_msgs/Twist      linear.x, angular.z; non-finite ignored,
                                                     out-of-range clamped (rate-limited warnings)

All stamps are sim time. robotN/lidar sits at JackalSpec.lidar_offset_m in robotN/base_link, pitched
by lidar_mount_pitch_deg (SimWorld.lidar_extrinsic, the mount every scan is cast from). odom -> base_link
is the odometry estimate (the /robotN/odom pose) and map -> odom = true pose * inverse(estimate) carries
its drift, so map -> base_link is the true pose; without odometry noise map -> odom is the identity.

The per-tick messages (/clock, odometry, /tf, clouds, LiDAR poses) go out as their serialised bytes
(ctramp_common.cdr, publish(bytes)): what rclpy would serialise from ctramp_common.conversions'
messages, for about a third of the CPU (benchmarks/bench_publish.py, docs/performance.md).
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import PointCloud2
from tf2_msgs.msg import TFMessage

from ctramp_common import cdr
from ctramp_common import conversions as conv
from ctramp_common import tf_conversions as tfc
from ctramp_common.frames import map_to_odom_xyzw
from ctramp_common.live_parameters import declare_parameters
from ctramp_common.diagnostics import OK, WARN, NodeHealth
from ctramp_common.diagnostics_publisher import DiagnosticsPublisher
from ctramp_common.node_runtime import run_node
from ctramp_common.parameters import specs_from_table
from ctramp_common.qos import CLOCK_QOS, MAP_QOS, ODOM_QOS, SENSOR_QOS, TF_QOS, TF_STATIC_QOS
from ctramp_common.transforms import rotation_to_quat
from ctramp_msgs.msg import HeightMap
from ctramp_sim.odometry import OdometryNoise, OdomSample
from ctramp_sim.sim_config import (PARAMETERS, RULES, ParameterError, check_run_parameters, jackal_spec_from_parameters,
                                   lidar_config_from_parameters, odometry_noise_config, scan_phase_s,
                                   start_poses_from_parameters, terrain_from_parameters)
from ctramp_sim.pybullet_loader import banner as pybullet_banner
from ctramp_sim.world import SimWorld


@dataclass
class _RobotIo:
    name: str
    odom_pub: object
    points_pub: object
    pose_pub: object
    noise: OdometryNoise
    next_scan_s: float = 0.0
    last_cmd_s: float = 0.0
    stopped: bool = True
    odom_cdr: cdr.OdometryCdr = field(init=False)       # the serialised messages of its publishers
    points_cdr: cdr.PointCloud2Cdr = field(init=False)
    pose_cdr: cdr.PoseStampedCdr = field(init=False)

    def __post_init__(self) -> None:
        self.odom_cdr = cdr.OdometryCdr("map", f"{self.name}/base_link")
        self.points_cdr = cdr.PointCloud2Cdr(f"{self.name}/lidar")
        self.pose_cdr = cdr.PoseStampedCdr("map")


class SimNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("ctramp_sim", **kwargs)
        self.params = declare_parameters(self, specs_from_table(PARAMETERS, RULES), apply=self._apply_parameters)
        p = self.params.values   # start_poses: None when unset
        self.terrain = terrain_from_parameters(p)
        starts = start_poses_from_parameters(p, self.terrain)
        self.lidar_cfg = lidar_config_from_parameters(p)
        physics = check_run_parameters(p)
        self.spec = jackal_spec_from_parameters(p)   # the LiDAR at lidar_mount_height_m
        self.world = SimWorld(self.terrain, starts, self.lidar_cfg, gui=bool(p["gui"]), physics=physics,
                              spec=self.spec, ray_caster=p["lidar_ray_caster"])
        self.get_logger().debug(pybullet_banner())   # kept off the terminal (pybullet_loader)
        self.tick_s = 1.0 / p["odom_rate_hz"]
        self.cmd_timeout_s = float(p["cmd_vel_timeout_s"])
        self.bad_cmd_count = 0
        self.lost_sim_s = 0.0   # sim time given up to stay locked to the wall clock (see _tick)
        self._next_tick_s = 0.0
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", CLOCK_QOS)
        self.truth_pub = self.create_publisher(HeightMap, "/world/ground_truth", MAP_QOS)
        self.tf_pub = self.create_publisher(TFMessage, "/tf", TF_QOS)
        self.tf_static_pub = self.create_publisher(TFMessage, "/tf_static", TF_STATIC_QOS)
        self.robots: list[_RobotIo] = []
        for k in range(self.world.num_robots):
            name = f"robot{k + 1}"
            self.robots.append(_RobotIo(
                name,
                self.create_publisher(Odometry, f"/{name}/odom", ODOM_QOS),
                self.create_publisher(PointCloud2, f"/{name}/points", SENSOR_QOS),
                self.create_publisher(PoseStamped, f"/{name}/lidar_pose", SENSOR_QOS),
                OdometryNoise(odometry_noise_config(p, k)),
                next_scan_s=scan_phase_s(k, self.world.num_robots, self.lidar_cfg.period_s, self.tick_s,
                                         bool(p["lidar_stagger"]))))
            self.create_subscription(Twist, f"/{name}/cmd_vel", lambda msg, k=k: self._on_cmd_vel(k, msg), 10)
        self.truth_pub.publish(conv.heightmap_to_msg(self.terrain.heights, self.terrain.resolution_m, 0.0))
        start = conv.s_to_stamp(self.world.sim_time_s)
        self.tf_static_pub.publish(tfc.tf_message(tfc.lidar_static_tf(io.name, self.world.lidar_extrinsic, start)
                                                  for io in self.robots))
        self.clock_cdr = cdr.ClockCdr()
        self.tf = cdr.TFMessageCdr([edge for io in self.robots for edge in tfc.robot_edges(io.name)])
        rtf = float(p["real_time_factor"])
        self.rtf = rtf
        self._wall0: float | None = None
        self._timer = self._tick_timer(rtf)
        # health on /diagnostics, stamped and windowed in sim time (this node's clock is the wall's)
        self.diag = DiagnosticsPublisher(self, "sim", "sim", now_s=lambda: self.world.sim_time_s,
                                         on_report=self._report_health)
        self._reported: tuple[float, float, float] | None = None   # (wall, sim, sim time given up)
        self.get_logger().info(f"{self.world.num_robots} robot(s) on a {self.terrain.size_m:.1f} m terrain, "
                               f"starts {np.round(starts, 2).tolist()}, RTF target {rtf or 'max'}")

    def _tick_timer(self, rtf: float):
        period = self.tick_s / rtf if rtf > 0 else 0.001
        # A wall (steady) clock: with use_sim_time the node clock would wait on our own /clock.
        return self.create_timer(period, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _apply_parameters(self, p: dict, changed: dict) -> None:
        """A live change (ros2 param set): a new pace re-anchors the wall-clock lock at once."""
        self.cmd_timeout_s = p["cmd_vel_timeout_s"]
        if "real_time_factor" in changed:
            self.rtf, self._wall0 = p["real_time_factor"], None
            self.destroy_timer(self._timer)
            self._timer = self._tick_timer(self.rtf)
        self.get_logger().info(f"parameters set: {changed}")

    # ------------------------------------------------------------- running
    def _on_cmd_vel(self, k: int, msg: Twist) -> None:
        v, w = msg.linear.x, msg.angular.z
        self.diag.received(f"/{self.robots[k].name}/cmd_vel")
        if not (np.isfinite(v) and np.isfinite(w)):
            self.bad_cmd_count += 1
            self.diag.dropped("cmd_vel non-finite")
            self.get_logger().warning(f"{self.robots[k].name}/cmd_vel ignored: non-finite ({v}, {w}) "
                                      f"[{self.bad_cmd_count} bad so far]", throttle_duration_sec=5.0)
            return
        applied = self.world.set_cmd_vel(k, v, w)
        if abs(applied[0] - v) > 1e-6 or abs(applied[1] - w) > 1e-6:
            self.bad_cmd_count += 1
            self.diag.dropped("cmd_vel clamped")
            self.get_logger().warning(f"{self.robots[k].name}/cmd_vel ({v:.3g}, {w:.3g}) clamped to "
                                      f"({applied[0]:.3g}, {applied[1]:.3g}) [{self.bad_cmd_count} bad so far]",
                                      throttle_duration_sec=5.0)
        self.robots[k].last_cmd_s = self.world.sim_time_s
        self.robots[k].stopped = False

    # How far the sim may run behind the wall clock and still catch up (25 ticks = 0.5 s at 50 Hz).
    # On 2 cores shared with 6 robots' processes the sim is often descheduled for more than 5 ticks
    # (a scan tick alone takes longer than one tick); re-anchoring that early lost the time for good.
    MAX_CATCH_UP_TICKS = 25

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
            behind_s = (time.monotonic() - self._wall0) * self.rtf - self._next_tick_s
            if behind_s > self.tick_s:
                self.lost_sim_s += behind_s
                self.get_logger().warning(
                    f"cannot keep real_time_factor {self.rtf:g}: {behind_s:.2f} s of sim time given up "
                    f"({self.lost_sim_s:.1f} s so far); the machine is too busy (or still starting the other "
                    "nodes)", throttle_duration_sec=10.0)
            self._wall0 = time.monotonic() - self._next_tick_s / self.rtf

    def _step_one_tick(self) -> None:
        self._next_tick_s += self.tick_s
        self.world.step_until(self._next_tick_s)
        now = self.world.sim_time_s
        # Every message is sent as its CDR bytes (ctramp_common.cdr: the bytes rclpy would serialise
        # from the conversions' messages, at a fraction of the CPU); each stamped with the tick's time.
        sec, nanosec = conv.s_to_sec_nanosec(now)
        self.clock_pub.publish(self.clock_cdr.encode(sec, nanosec))
        for k, io in enumerate(self.robots):
            if self.cmd_timeout_s > 0 and not io.stopped and now - io.last_cmd_s > self.cmd_timeout_s:
                self.world.set_cmd_vel(k, 0.0, 0.0)
                io.stopped = True
            true = self.world.odometry(k)
            odom = io.noise.apply(true)
            io.odom_pub.publish(io.odom_cdr.encode(sec, nanosec, odom.pose.position, odom.pose.quaternion_xyzw,
                                                   odom.twist.linear_body, odom.twist.angular_body))
            self._update_tf(k, sec, nanosec, true, odom)
        self.tf_pub.publish(self.tf.encode())
        for k, io in enumerate(self.robots):
            if now < io.next_scan_s - 1e-9:
                continue
            io.next_scan_s += self.lidar_cfg.period_s
            scan = self.world.scan(k)
            io.points_pub.publish(io.points_cdr.encode(sec, nanosec, scan.points_sensor))
            io.pose_pub.publish(io.pose_cdr.encode(sec, nanosec, scan.sensor_position,
                                                   rotation_to_quat(scan.sensor_rotation)))

    def _update_tf(self, k: int, sec: int, nanosec: int, true: OdomSample, odom: OdomSample) -> None:
        """Robot k's map -> odom (the drift: true * inverse(estimate); identity when exact) and
        odom -> base_link (the estimate, exactly the /odom pose)."""
        if odom is true:
            self.tf.set(2 * k, sec, nanosec)
        else:
            self.tf.set(2 * k, sec, nanosec, *map_to_odom_xyzw(true.pose.position, true.pose.quaternion_xyzw,
                                                               odom.pose.position, odom.pose.quaternion_xyzw))
        self.tf.set(2 * k + 1, sec, nanosec, odom.pose.position, odom.pose.quaternion_xyzw)

    def _report_health(self, health: NodeHealth) -> None:
        """Sim time, the real-time factor reached since the last report, and sim time given up
        (WARN when some was given up since the last report: the machine cannot keep the target)."""
        wall, sim = time.monotonic(), self.world.sim_time_s
        last, self._reported = self._reported, (wall, sim, self.lost_sim_s)
        health.set("sim_time_s", round(sim, 3))
        health.set("real_time_factor_target", self.rtf)
        if last is not None and wall > last[0]:
            health.set("real_time_factor", round((sim - last[1]) / (wall - last[0]), 3))
        grew = last is not None and self.lost_sim_s > last[2]
        health.set("sim_time_given_up_s", round(self.lost_sim_s, 3), WARN if grew else OK,
                   f"cannot keep real_time_factor {self.rtf:g}")
        health.set("robots", len(self.robots))

    def destroy_node(self) -> None:
        self.world.close()
        super().destroy_node()

def main(args: list[str] | None = None) -> int:
    return run_node(SimNode, "ctramp-sim", args, config_errors=(ParameterError,))


if __name__ == "__main__":
    sys.exit(main())
