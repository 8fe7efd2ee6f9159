"""Inference node, one per observer robot (thesis 3.2 steps 3-5).

Subscribes its robot's `elevation_map` (ctramp_msgs/HeightMap) and `peer_trajectories`
(ctramp_msgs/PeerTrajectoryUpdate, from the relay); predicts when a peer trajectory arrives or
grows, or the map changes (rate-limited by `min_period_s`, latest data wins, never a queue of
stale work); publishes `predicted_map` (nav_msgs/OccupancyGrid heightmap, 0..100 = 0..1 m),
`predicted_heightmap` (ctramp_msgs/HeightMap with confidence) and `working_obstacles`
(nav_msgs/OccupancyGrid 100/0/-1: observed cells as observed, predicted cells filled — the
navigator's working map). With several peers it predicts with each trajectory and fuses per
ctramp_inference.fusion (observed cells win, then the most confident peer).

Exit code 2 at start-up when the weights are missing, corrupt or do not match their config.
"""
from __future__ import annotations

import sys
import time

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from ctramp_inference.fusion import fuse_predictions, working_obstacles
from ctramp_relay.trajectory_receiver import PeerTrajectoryReceiver
from ctramp_mapping.layers import ObstacleConfig, height_occupancy, obstacle_grid
from ctramp_common.conversions import heightmap_from_msg, heightmap_to_msg, occupancy_grid_msg
from ctramp_common.qos import MAP_QOS, PEER_QOS
from ctramp_msgs.msg import HeightMap, PeerTrajectoryUpdate
from nav_msgs.msg import OccupancyGrid
from ctramp_common.node_runtime import run_node

CONFIG_ERROR_EXIT = 2


class InferenceNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("inference", **kwargs)
        d = self.declare_parameter
        d("robot_id", "robot1", ParameterDescriptor(description="this (observer) robot's id"))
        d("model_dir", "models", ParameterDescriptor(description="directory of the trained weights"))
        d("method", "vae_cl", ParameterDescriptor(
            description="predictor: vae_cl (CTrAMP + VAEs), vae (baseline) or vae_traj_raster"))
        d("min_period_s", 0.25, ParameterDescriptor(
            description="[s] at most one prediction per period; newer inputs replace pending ones"))
        d("min_peer_points", 5, ParameterDescriptor(
            description="peer trajectories with fewer points are not used"))
        d("working_min_confidence", 0.5, ParameterDescriptor(
            description="[0..1] predicted cells below this confidence stay unknown in working_obstacles"))
        d("obstacle_height_m", 0.6, ParameterDescriptor(
            description="[m] height above local ground that makes an observed cell an obstacle"))
        d("region_threshold", -1.0, ParameterDescriptor(
            description="[0..1] fill a cell when the predicted-region probability exceeds this; "
                        "-1 = the threshold stored with the model"))
        d("num_threads", 1, ParameterDescriptor(description="torch CPU threads"))
        p = self.get_parameter
        self.robot_id = p("robot_id").value
        self.min_period_s = float(p("min_period_s").value)
        self.min_peer_points = int(p("min_peer_points").value)
        self.working_min_conf = float(p("working_min_confidence").value)
        self.obstacle_cfg = ObstacleConfig(obstacle_height_m=float(p("obstacle_height_m").value))
        rt = float(p("region_threshold").value)
        if rt != -1.0 and not 0.0 <= rt <= 1.0:
            raise ValueError(f"region_threshold must be -1 or in [0, 1], got {rt}")
        self.region_threshold = None if rt == -1.0 else rt
        if self.min_period_s < 0 or not 0 <= self.working_min_conf <= 1 or self.min_peer_points < 1:
            raise ValueError("invalid parameter: min_period_s >= 0, working_min_confidence in [0, 1] "
                             "and min_peer_points >= 1 are required")

        import torch
        torch.set_num_threads(max(1, int(p("num_threads").value)))
        from ctramp_inference.predictor import MapPredictor
        self.predictor = MapPredictor.load(p("model_dir").value, method=p("method").value)

        self.receiver = PeerTrajectoryReceiver(self_id=self.robot_id)
        self.map = None               # HeightMapArrays of the latest elevation_map
        self.map_version = 0
        self.done_key = None          # (map_version, peer versions) of the last prediction
        self.pending_since: float | None = None
        self.last_run = -1e9
        self.cache: dict[str, tuple[tuple, object]] = {}
        self.predictions_made = 0
        self.peer_grown_at: dict[str, float] = {}

        self.pub_map = self.create_publisher(OccupancyGrid, "predicted_map", MAP_QOS)
        self.pub_height = self.create_publisher(HeightMap, "predicted_heightmap", MAP_QOS)
        self.pub_working = self.create_publisher(OccupancyGrid, "working_obstacles", MAP_QOS)
        self.create_subscription(HeightMap, "elevation_map", self.on_map, MAP_QOS)
        self.create_subscription(PeerTrajectoryUpdate, "peer_trajectories", self.on_peer, PEER_QOS)
        self.create_timer(0.05, self.maybe_predict)
        self.get_logger().info(f"{self.robot_id}: predicting with '{p('method').value}' "
                               f"from {p('model_dir').value}")

    # ---- inputs ---------------------------------------------------------------
    def on_map(self, msg: HeightMap) -> None:
        try:
            arrays = heightmap_from_msg(msg)
        except ValueError as exc:
            self.get_logger().warning(f"dropped malformed elevation_map: {exc}", throttle_duration_sec=5.0)
            return
        self.map = arrays
        self.map_version += 1
        self.request()

    def on_peer(self, msg: PeerTrajectoryUpdate) -> None:
        result = self.receiver.add_msg(msg)
        if not result.accepted:
            self.get_logger().warning(f"rejected peer trajectory update from '{msg.source_robot_id}': "
                                      f"{result.reason}", throttle_duration_sec=5.0)
            return
        if result.new_points:
            self.peer_grown_at[msg.source_robot_id] = time.monotonic()
            self.request()
            self.maybe_predict()   # low latency: predict now unless rate-limited

    def request(self) -> None:
        if self.pending_since is None:
            self.pending_since = time.monotonic()

    # ---- prediction -----------------------------------------------------------
    def peer_points(self, peer: str):
        """Every point received from the peer, in order; gaps (never delivered, or dropped by
        the radio's dropout model) are skipped rather than waited for."""
        pts, known = self.receiver.all_points(peer)
        return pts[known]

    def usable_peers(self) -> list[str]:
        return [peer for peer in self.receiver.peers()
                if self.receiver.known_count(peer) >= self.min_peer_points]

    def maybe_predict(self) -> None:
        if self.pending_since is None or self.map is None:
            return
        if time.monotonic() - self.last_run < self.min_period_s:
            return
        peers = self.usable_peers()
        key = (self.map_version, tuple((p, self.receiver.version(p)) for p in peers))
        self.pending_since = None
        if not peers or key == self.done_key:
            return
        self.last_run = time.monotonic()
        observed = self.map.elevation
        preds = []
        # most recently grown peer first: it wins ties in the fusion rule
        for peer in sorted(peers, key=lambda q: -self.peer_grown_at.get(q, 0.0)):
            pkey = (self.map_version, self.receiver.version(peer))
            cached = self.cache.get(peer)
            if cached is None or cached[0] != pkey:
                xy = self.peer_points(peer)[:, :2]
                cached = (pkey, self.predictor.predict(observed, xy, region_threshold=self.region_threshold))
                self.cache[peer] = cached
            preds.append(cached[1])
        fused = fuse_predictions(observed, preds)
        self.publish(fused)
        self.done_key = key
        self.predictions_made += 1

    def publish(self, fused) -> None:
        m = self.map
        stamp = self.get_clock().now().nanoseconds * 1e-9
        self.pub_height.publish(heightmap_to_msg(fused.height, m.resolution_m, stamp,
                                                 confidence=fused.confidence, origin_xy_m=m.origin_xy_m))
        self.pub_map.publish(occupancy_grid_msg(height_occupancy(fused.height), m.resolution_m, stamp,
                                                origin_xy_m=m.origin_xy_m))
        observed_obs = obstacle_grid(m.elevation, m.resolution_m, self.obstacle_cfg)
        self.pub_working.publish(occupancy_grid_msg(
            working_obstacles(observed_obs, fused, self.working_min_conf), m.resolution_m, stamp,
            origin_xy_m=m.origin_xy_m))


def main(args: list[str] | None = None) -> int:
    from ctramp_inference.predictor import ModelLoadError
    return run_node(InferenceNode, "ctramp-inference", args, config_errors=(ModelLoadError,))

if __name__ == "__main__":
    sys.exit(main())
