"""Per-robot elevation mapping node (run in the robot's namespace).

    python -m ctramp_mapping.mapping_node --ros-args -r __ns:=/robot1 -p robot_id:=robot1

In:  points (sensor_msgs/PointCloud2, sensor-data QoS, frame <robot_id>/lidar),
     odom (nav_msgs/Odometry, base_link pose in map),
     /tf_static (tf2_msgs/TFMessage: the LiDAR extrinsic <robot_id>/base_link -> cloud frame; until
     one arrives, the lidar_extrinsic parameter; ctramp_mapping.extrinsic_listener).
Fusion: cloud points -> base_link by the extrinsic (rotation and offset) -> map by the odometry pose.
Out (reliable + transient_local, depth 1): elevation_map (ctramp_msgs/HeightMap, heights +
     variance + confidence), map (OccupancyGrid heightmap encoding), obstacles (OccupancyGrid
     100/0/-1), trajectory (ctramp_msgs/Trajectory, full, first_index 0).
Health on /diagnostics (ctramp_common.diagnostics_publisher, 1 Hz): input rates and ages, drops
by reason (each also a rate-limited warning: wrong frame, malformed cloud, odometry missing or
too old), and, counted but never warned about, what real LiDARs always send: no-return points
(NaN or all zero), returns beyond the map, empty sweeps.
Publishing: the three map layers at publish_rate_hz when the map changed, after every
publish_every_n_scans fused scans (if > 0), and on demand via the std_srvs/Trigger service
publish_map (always publishes, changed or not).
Crash recovery: with checkpoint_dir set, map and trajectory are checkpointed every
checkpoint_period_s and at shutdown (ctramp_mapping.checkpoint) and restored at start.
With rolling:=true the map is a size_m square around the robot that moves by whole cells
(ctramp_mapping.elevation_map); every published map carries its origin then.
"""
from __future__ import annotations

import sys
import time
from collections import Counter

import numpy as np
from ctramp_msgs.msg import HeightMap, Trajectory
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointCloud2
from std_srvs.srv import Trigger

from ctramp_common import conversions as rc
from ctramp_common.frames import RigidTransform
from ctramp_common.diagnostics import OK, WARN, NodeHealth
from ctramp_common.diagnostics_publisher import DiagnosticsPublisher
from ctramp_common.live_parameters import declare_parameters
from ctramp_common.parameters import specs_from_table
from ctramp_common.qos import MAP_QOS, SENSOR_QOS
from ctramp_mapping.checkpoint import CheckpointError, Checkpointer
from ctramp_mapping.cloud_queue import CloudQueue
from ctramp_mapping.elevation_map import ElevationMap
from ctramp_mapping.extrinsic_listener import LidarExtrinsicListener
from ctramp_mapping.layers import height_occupancy, obstacle_grid
from ctramp_mapping.mapping_config import RULES, DESCRIPTIONS, configs_from_parameters, parameter_defaults
from ctramp_mapping.odometry_buffer import OdometryBuffer, implausible_pose
from ctramp_mapping.trajectory_recorder import TrajectoryRecorder
from ctramp_common.transforms import quat_to_rotation
from ctramp_common.node_runtime import run_node

WARN_PERIOD_S = 5.0
MAX_PENDING_CLOUDS = 8
# /diagnostics levels: [s] of node clock since the newest message, WARN then ERROR
POINTS_LATE_S, POINTS_STOPPED_S = 2.0, 10.0
ODOM_LATE_S, ODOM_STOPPED_S = 1.0, 5.0
NORMAL_COUNTS = ("points.no_return", "points.out_of_range", "points.height_rejected", "points.outside_map",
                 "points.used", "clouds.empty")


class MappingNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("elevation_mapping", **kwargs)
        table = {name: (Parameter.Type.DOUBLE_ARRAY if default is None else default, DESCRIPTIONS[name])
                 for name, default in parameter_defaults().items()}   # None: typed, unset
        self.params = declare_parameters(self, specs_from_table(table, RULES), apply=self._apply_parameters)
        self.cfg, map_cfg = configs_from_parameters(self.params.values)
        self.emap = ElevationMap(map_cfg)
        self.obstacle_cfg = self.cfg.obstacle_config()
        self.odom = OdometryBuffer(self.cfg.odometry_buffer_config())
        self.trajectory = TrajectoryRecorder(self.cfg.trajectory_min_distance_m)
        self.extrinsic = LidarExtrinsicListener(self, self.cfg.lidar_extrinsic_choice(),
                                                f"{self.cfg.robot_id}/base_link", self.cfg.expected_cloud_frame,
                                                self._drop)
        if self.cfg.lidar_offset_xyz is not None:
            self.get_logger().warning("parameter lidar_offset_xyz is deprecated: set lidar_extrinsic "
                                      "(x y z roll pitch yaw) instead; used now as x y z with no rotation")
        self.drops: Counter[str] = Counter()
        self._last_warn: dict[str, float] = {}
        self._pending: CloudQueue[PointCloud2] = CloudQueue(MAX_PENDING_CLOUDS)
        self._published_revision = -1
        self._published_traj_revision = -1
        self._scans_since_publish = 0
        # inputs, drops by reason, what real sensors always do (counted, never warned), checkpoint
        self.diag = DiagnosticsPublisher(self, "mapping", self.cfg.robot_id, on_report=self._report_health)
        self.diag.add_input("points", POINTS_LATE_S, POINTS_STOPPED_S)
        self.diag.add_input("odom", ODOM_LATE_S, ODOM_STOPPED_S)
        for key in NORMAL_COUNTS:   # reported from the start
            self.diag.counted(key, 0)
        self._checkpoint_state: tuple[str, int] = ("off", OK)
        self.checkpoints = Checkpointer(self.cfg.checkpoint_dir, self.cfg.robot_id) if self.cfg.checkpoint_dir else None
        self._restored = self._restore_checkpoint()

        self.pub_height = self.create_publisher(HeightMap, "elevation_map", MAP_QOS)
        self.pub_map = self.create_publisher(OccupancyGrid, "map", MAP_QOS)
        self.pub_obstacles = self.create_publisher(OccupancyGrid, "obstacles", MAP_QOS)
        self.pub_traj = self.create_publisher(Trajectory, "trajectory", MAP_QOS)
        self.create_subscription(PointCloud2, "points", self._on_cloud, SENSOR_QOS)
        self.create_subscription(Odometry, "odom", self._on_odom, SENSOR_QOS)
        self.create_service(Trigger, "publish_map", self._on_publish_service)
        self._map_timer = (self.create_timer(1.0 / self.cfg.publish_rate_hz, self._on_map_timer)
                           if self.cfg.publish_rate_hz > 0 else None)
        self._traj_timer = self.create_timer(1.0 / self.cfg.trajectory_rate_hz, self._on_trajectory_timer)
        if self.checkpoints is not None and self.cfg.checkpoint_period_s > 0:
            self.create_timer(self.cfg.checkpoint_period_s, self.save_checkpoint)
        self.get_logger().info(f"mapping {self.cfg.robot_id}, clouds in {self.cfg.expected_cloud_frame}: "
                               f"{self.cfg}, {map_cfg}")

    def _apply_parameters(self, values: dict, changed: dict) -> None:
        """A live change (ros2 param set) takes effect at once: obstacle layer, publishing, waits."""
        cfg, _ = configs_from_parameters(values)   # ValueError names the parameter
        self.cfg, self.obstacle_cfg = cfg, cfg.obstacle_config()
        self.trajectory.min_distance_m = cfg.trajectory_min_distance_m
        if "publish_rate_hz" in changed:
            if self._map_timer is not None:
                self.destroy_timer(self._map_timer)
            self._map_timer = (self.create_timer(1.0 / cfg.publish_rate_hz, self._on_map_timer)
                               if cfg.publish_rate_hz > 0 else None)
        if "trajectory_rate_hz" in changed:
            self.destroy_timer(self._traj_timer)
            self._traj_timer = self.create_timer(1.0 / cfg.trajectory_rate_hz, self._on_trajectory_timer)
        if {"obstacle_height_m", "ground_window_m", "step_height_m", "step_window_m", "height_max_m"} & set(changed):
            self._published_revision = -1   # the layers change: published again on the next timer
        self.get_logger().info(f"parameters set: {changed}")

    # -- input -------------------------------------------------------------------------------
    def _drop(self, reason: str, detail: str) -> None:
        """Count a dropped input; warn at most once per WARN_PERIOD_S per reason."""
        self.drops[reason] += 1
        self.diag.dropped(reason)
        now = time.monotonic()
        if now - self._last_warn.get(reason, -np.inf) >= WARN_PERIOD_S:
            self._last_warn[reason] = now
            self.get_logger().warning(f"dropped ({reason}, {self.drops[reason]} so far): {detail}")

    def _on_odom(self, msg: Odometry) -> None:
        self.diag.received("odom")
        if msg.header.frame_id != self.cfg.map_frame:
            self._drop("odom frame", f"odometry in frame '{msg.header.frame_id}', expected '{self.cfg.map_frame}'")
            return
        stamp, pos, quat = rc.odometry_pose(msg)
        map_cfg = self.emap.config
        now = self.get_clock().now().nanoseconds * 1e-9   # 0 until /clock runs: then the newest pose
        if now > 0 and self.cfg.max_stamp_ahead_s > 0:
            self._forget_future_poses(now + self.cfg.max_stamp_ahead_s)
        now = now if now > 0 else (self.odom.newest_stamp_s if np.isfinite(self.odom.newest_stamp_s) else 0.0)
        reason = implausible_pose(stamp, now, self.cfg.max_stamp_ahead_s, pos, self.emap.origin_xy_m,
                                  map_cfg.size_m) \
            or self.odom.add(stamp, pos, quat)
        if reason:
            self._drop("odom", reason)
            return
        if self._restored:  # first pose after a restore: the clock may have started again
            self._restored = False
            if shift := self.trajectory.continue_at(stamp):
                self.get_logger().warning(f"clock is {-shift:.1f} s behind the restored trajectory: "
                                          "its stamps were shifted to end before now")
        self.trajectory.add(stamp, float(pos[0]), float(pos[1]), float(pos[2]))
        self._fuse_pending(force=False)

    def _forget_future_poses(self, limit_s: float) -> None:
        """Poses taken before /clock ran could not be checked: drop those now ahead of the clock."""
        if self.odom.newest_stamp_s <= limit_s:
            return
        n = self.odom.drop_after(limit_s)
        self.trajectory.drop_after(limit_s)
        self._drop("future odom", f"{n} pose(s) taken before the clock ran are stamped more than "
                   f"{self.cfg.max_stamp_ahead_s:g} s ahead of it now: forgotten")

    def _on_cloud(self, msg: PointCloud2) -> None:
        self.diag.received("points")
        if msg.header.frame_id != self.cfg.expected_cloud_frame:
            self._drop("cloud frame", f"cloud in frame '{msg.header.frame_id}', "
                       f"expected '{self.cfg.expected_cloud_frame}'")
            return
        if not self._pending.push(rc.stamp_to_s(msg.header.stamp), msg):
            self._drop("no pose", "too many clouds waiting for odometry")
        self._fuse_pending(force=False)

    def _fuse_pending(self, force: bool) -> None:
        """Fuse waiting clouds whose stamp odometry now covers (or, when force, that waited too long)."""
        for stamp, msg in self._pending.pop_ready(self.odom.newest_stamp_s, force):
            self._fuse(msg, stamp)

    def _fuse(self, msg: PointCloud2, stamp: float) -> None:
        pose = self.odom.lookup(stamp)
        if not pose.ok:
            self._drop("no pose", pose.reason)
            return
        try:
            points = rc.pointcloud2_to_xyz(msg)
        except ValueError as exc:
            self._drop("bad cloud", str(exc))
            return
        # lidar -> base_link (the extrinsic), then base_link -> map (the odometry pose)
        lidar = RigidTransform(quat_to_rotation(pose.quaternion), pose.position) @ self.extrinsic.transform
        stats = self.emap.fuse(points, lidar.rotation, lidar.translation, stamp)
        if self._count_normal_points(points, stats):
            return
        if stats.rejected:
            self._drop("scan rejected", f"{stats.rejected} (of {stats.n_input} points: {stats.n_no_return} no return, "
                       f"{stats.n_out_of_range} out of range, {stats.n_height_rejected} too low/high, "
                       f"{stats.n_outside_map} outside the map)")
            return
        self._scans_since_publish += 1
        n = self.cfg.publish_every_n_scans
        if n and self._scans_since_publish >= n:
            self.publish_map()

    def _count_normal_points(self, points: np.ndarray, stats) -> bool:
        """Count on /diagnostics what real LiDARs always send: no-return points (NaN, or all zero
        as ouster-ros sends them), returns beyond the map or out of range, and sweeps (sectors)
        with nothing usable in them. True when the cloud was such an empty sweep."""
        d = self.diag
        d.counted("points.no_return", stats.n_no_return)
        d.counted("points.out_of_range", stats.n_out_of_range)
        d.counted("points.height_rejected", stats.n_height_rejected)
        d.counted("points.outside_map", stats.n_outside_map)
        d.counted("points.used", stats.n_used)
        empty = stats.n_input == 0 or (stats.n_used == 0 and stats.n_input == stats.n_no_return
                                       + stats.n_out_of_range + stats.n_height_rejected + stats.n_outside_map)
        if empty:
            d.counted("clouds.empty")
        return empty

    def _report_health(self, health: NodeHealth) -> None:
        emap = self.emap
        health.set("map.scans_fused", emap.scans_fused)
        health.set("map.known_cells", int(np.count_nonzero(emap.known)))
        state, level = self._checkpoint_state
        health.set("checkpoint", state, level, f"checkpoint: {state}")
        if self.checkpoints is not None:
            health.set("checkpoint.path", str(self.checkpoints.path))
            health.set("checkpoint.saves", self.checkpoints.saves)

    # -- output ------------------------------------------------------------------------------
    def _on_map_timer(self) -> None:
        self._expire_pending()
        if self.emap.revision != self._published_revision:
            self.publish_map()

    def _expire_pending(self) -> None:
        if self._pending.overdue(self.odom.newest_stamp_s, self.cfg.cloud_wait_s):
            self._fuse_pending(force=True)

    def publish_map(self) -> None:
        emap, cfg = self.emap, self.cfg
        res = emap.resolution_m
        origin = emap.origin_xy_m   # a rolling map's moves with the robot
        stamp = emap.last_stamp_s if np.isfinite(emap.last_stamp_s) else 0.0
        known = emap.known
        self.pub_height.publish(rc.heightmap_to_msg(emap.elevation, res, stamp, variance=emap.variance,
                                                    confidence=known.astype(np.float32),
                                                    frame_id=cfg.map_frame, origin_xy_m=origin))
        self.pub_map.publish(rc.occupancy_grid_msg(height_occupancy(emap.elevation, cfg.height_max_m),
                                                   res, stamp, frame_id=cfg.map_frame, origin_xy_m=origin))
        obstacles = obstacle_grid(emap.elevation, res, self.obstacle_cfg)
        self.pub_obstacles.publish(rc.occupancy_grid_msg(obstacles, res, stamp, frame_id=cfg.map_frame,
                                                         origin_xy_m=origin))
        self._published_revision = emap.revision
        self._scans_since_publish = 0

    def _on_publish_service(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.publish_map()
        response.success = True
        response.message = (f"published revision {self.emap.revision}: {int(self.emap.known.sum())} known cells, "
                            f"{self.emap.scans_fused} scans fused, drops {dict(self.drops)}")
        return response

    def _on_trajectory_timer(self) -> None:
        if self.trajectory.revision == self._published_traj_revision or len(self.trajectory) == 0:
            return
        self.pub_traj.publish(rc.trajectory_msg(self.cfg.robot_id, self.trajectory.stamps,
                                                self.trajectory.xyz, frame_id=self.cfg.map_frame,
                                                first_index=0))
        self._published_traj_revision = self.trajectory.revision

    # -- crash recovery ----------------------------------------------------------------------
    def _restore_checkpoint(self) -> bool:
        if self.checkpoints is None:
            return False
        try:
            ckpt = self.checkpoints.restore(self.emap, self.trajectory)
        except CheckpointError as exc:
            self.get_logger().warning(f"checkpoint refused, starting with an empty map: {exc}")
            self._checkpoint_state = (f"refused ({exc}), started empty", WARN)
            return False
        self._checkpoint_state = ("restored" if ckpt is not None else "none to restore", OK)
        if ckpt is not None:
            self.get_logger().info(f"restored {self.checkpoints.path}: {ckpt.known_cells} known cells, "
                                   f"{len(self.trajectory)} trajectory points")
        return ckpt is not None

    def save_checkpoint(self) -> None:
        try:
            if self.checkpoints.save_if_changed(self.emap, self.trajectory):
                self._checkpoint_state = ("saved", OK)
        except OSError as exc:
            self._checkpoint_state = (f"cannot write: {exc}", WARN)
            self._drop("checkpoint", f"could not write {self.checkpoints.path}: {exc}")

    def on_shutdown(self) -> None:
        if self.checkpoints is not None:
            self.save_checkpoint()


def main(args: list[str] | None = None) -> int:
    return run_node(MappingNode, "ctramp-mapping", args)

if __name__ == "__main__":
    sys.exit(main())
