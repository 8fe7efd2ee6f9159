"""Inference node, one per observer robot (thesis 3.2 steps 3-5).

Subscribes its robot's `elevation_map` (ctramp_msgs/HeightMap) and `peer_trajectories`
(ctramp_msgs/PeerTrajectoryUpdate, from the relay); predicts when a peer trajectory arrives or
grows, or the map changes (rate-limited by `min_period_s`, latest data wins, never a queue of
stale work; a peer's prediction is made again at most every `peer_refresh_period_s` while
only its inputs moved on, ctramp_inference.prediction_cache); publishes `predicted_map`
(nav_msgs/OccupancyGrid heightmap, 0..100 = 0..1 m),
`predicted_heightmap` (ctramp_msgs/HeightMap with confidence) and `working_obstacles`
(nav_msgs/OccupancyGrid 100/0/-1: observed cells as observed, predicted cells filled — the
navigator's working map). With several peers it predicts with each trajectory and fuses per
ctramp_inference.fusion (observed cells win, then the most confident peer).

Map geometry is read from every elevation_map (origin, resolution, width, height) and peer
points are moved into that grid; prediction runs in windows of the model's trained extent
(ctramp_inference.windowing), so maps of any origin, size and resolution work. A map whose
resolution, size or data length disagree, or a peer trajectory in another frame than the
map's, is rejected with a counted, rate-limited warning (an empty frame_id is taken as the
map's frame).

Exit code 2 at start-up when the weights are missing, corrupt or do not match their config.
"""
from __future__ import annotations

import sys
import time

from rclpy.node import Node

from ctramp_inference.fusion import PeerFusion, apply_observed, fuse_peers, working_obstacles
from ctramp_inference.prediction_cache import PeerPredictionCache
from ctramp_inference.windowing import GridGeometry, grid_problem, predict_windowed
from ctramp_relay.trajectory_receiver import PeerTrajectoryReceiver
from ctramp_mapping.layers import ObstacleConfig, height_occupancy, obstacle_grid
from ctramp_common.conversions import heightmap_from_msg, heightmap_to_msg, occupancy_grid_msg
from ctramp_common.diagnostics import NodeHealth
from ctramp_common.diagnostics_publisher import DiagnosticsPublisher
from ctramp_common.live_parameters import declare_parameters
from ctramp_common.parameters import specs_from_table
from ctramp_inference.inference_params import PARAMETERS, REPREDICT, RULES
from ctramp_common.qos import MAP_QOS, PEER_QOS
from ctramp_msgs.msg import HeightMap, PeerTrajectoryUpdate
from nav_msgs.msg import OccupancyGrid
from ctramp_common.node_runtime import run_node

CONFIG_ERROR_EXIT = 2
MAP_LATE_S, MAP_STOPPED_S = 5.0, 30.0   # /diagnostics: [s] since the newest elevation_map, WARN then ERROR


class InferenceNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("inference", **kwargs)
        import torch   # seconds: not at module import
        from ctramp_inference.predictor import LIVE_OPTIONS, MapPredictor, ModelLoadError
        self.params = declare_parameters(self, specs_from_table(PARAMETERS, RULES), apply=self._apply_parameters,
                                         errors=(ValueError, ModelLoadError))
        p = self.params.values
        self.robot_id = p["robot_id"]
        self.cache = PeerPredictionCache(p["peer_refresh_period_s"])
        self._take_settings(p)
        torch.set_num_threads(max(1, p["num_threads"]))
        self.predictor = MapPredictor.load(p["model_dir"], method=p["method"], **LIVE_OPTIONS)

        self.receiver = PeerTrajectoryReceiver(self_id=self.robot_id)
        self.map = None               # HeightMapArrays of the latest elevation_map
        self.map_version = 0
        self.done_key = None          # (map_version, peer versions) of the last prediction
        # (map_version, ((peer, serial of its prediction), ...)) the published maps were fused from:
        # a relay delivery while the peer's prediction is held back changes nothing to publish
        self.published_from: tuple | None = None
        self.peer_serial: dict[str, int] = {}
        self.serial = 0
        # the peers' predictions fused, and what from: each new map is laid over it (fusion.PeerFusion)
        self.peer_fusion: tuple[tuple, PeerFusion] | None = None
        self.observed_obstacles: tuple[tuple, object] | None = None   # ((map_version, cfg), grid)
        self.pending_since: float | None = None
        self.last_run = -1e9
        self.refresh_due_s: float | None = None   # a held-back peer's prediction is due then
        self.predictions_made = 0
        self.peer_grown_at: dict[str, float] = {}
        self.geom: GridGeometry | None = None
        self.peer_frames: dict[str, str] = {}
        self.rejected: dict[str, int] = {}   # reason kind -> count, shown in the warnings
        self.warned_at: dict[str, float] = {}
        self.diag = DiagnosticsPublisher(self, "inference", self.robot_id, on_report=self._report_health)
        self.diag.add_input("elevation_map", MAP_LATE_S, MAP_STOPPED_S)
        self.diag.add_input("peer_trajectories", MAP_LATE_S, MAP_STOPPED_S, required=False)  # only in range
        self.prediction_ms: tuple[float, float] | None = None   # newest (compute, input-to-publication) [ms]

        self.pub_map = self.create_publisher(OccupancyGrid, "predicted_map", MAP_QOS)
        self.pub_height = self.create_publisher(HeightMap, "predicted_heightmap", MAP_QOS)
        self.pub_working = self.create_publisher(OccupancyGrid, "working_obstacles", MAP_QOS)
        self.create_subscription(HeightMap, "elevation_map", self.on_map, MAP_QOS)
        self.create_subscription(PeerTrajectoryUpdate, "peer_trajectories", self.on_peer, PEER_QOS)
        self.create_timer(0.05, self.maybe_predict)
        self.get_logger().info(f"{self.robot_id}: predicting with '{p['method']}' from {p['model_dir']}")

    def _take_settings(self, p: dict) -> None:
        """The settings the prediction loop reads, from the current parameter values."""
        self.min_period_s, self.min_peer_points = p["min_period_s"], p["min_peer_points"]
        self.working_min_conf = p["working_min_confidence"]
        self.obstacle_cfg = ObstacleConfig(obstacle_height_m=p["obstacle_height_m"])
        self.region_threshold = None if p["region_threshold"] == -1.0 else p["region_threshold"]

    def _apply_parameters(self, p: dict, changed: dict) -> None:
        """A live change (ros2 param set) takes effect at once; a new method's weights load first
        (ModelLoadError: refused, the old predictor stays)."""
        import torch
        from ctramp_inference.predictor import LIVE_OPTIONS, MapPredictor
        if "method" in changed:
            self.predictor = MapPredictor.load(p["model_dir"], method=p["method"], **LIVE_OPTIONS)
        if "num_threads" in changed:
            torch.set_num_threads(max(1, p["num_threads"]))
        self.cache.refresh_period_s = p["peer_refresh_period_s"]
        self._take_settings(p)
        self.published_from = None   # publish again with the new settings
        if any(name in changed for name in REPREDICT):
            self.cache = PeerPredictionCache(p["peer_refresh_period_s"])   # made with the old setting
            self.done_key = None
            self.request()
        self.get_logger().info(f"parameters set: {changed}")

    # ---- inputs ---------------------------------------------------------------
    def _reject(self, kind: str, text: str) -> None:
        """Count and warn, at most once per 5 s per kind (rclpy throttles per call site)."""
        self.rejected[kind] = self.rejected.get(kind, 0) + 1
        self.diag.dropped(kind)
        now = time.monotonic()
        if now - self.warned_at.get(kind, -1e9) >= 5.0:
            self.warned_at[kind] = now
            self.get_logger().warning(f"{text} ({self.rejected[kind]} {kind} rejected so far)")

    def on_map(self, msg: HeightMap) -> None:
        self.diag.received("elevation_map")
        o = msg.origin
        problem = grid_problem(float(msg.resolution), int(msg.width), int(msg.height), len(msg.data),
                               (o.position.x, o.position.y),
                               (o.orientation.x, o.orientation.y, o.orientation.z, o.orientation.w))
        try:
            if problem is not None:
                raise ValueError(problem)
            arrays = heightmap_from_msg(msg)
        except ValueError as exc:
            self._reject("maps", f"rejected elevation_map: {exc}")
            return
        frame_changed = self.map is None or self.map.frame_id != arrays.frame_id
        self.map = arrays
        self.geom = GridGeometry(arrays.origin_xy_m, arrays.resolution_m, *arrays.elevation.shape)
        if frame_changed:   # name the peers whose earlier trajectories this map's frame rules out
            for peer, frame in self.peer_frames.items():
                self._frame_ok(peer, frame)
        self.map_version += 1
        self.request()

    def _frame_ok(self, peer: str, frame: str) -> bool:
        if not frame or self.map is None or frame == self.map.frame_id:
            return True
        self._reject("peer trajectories", f"rejected trajectory of '{peer}': frame '{frame}' is not the "
                     f"map's frame '{self.map.frame_id}'")
        return False

    def on_peer(self, msg: PeerTrajectoryUpdate) -> None:
        self.diag.received("peer_trajectories")
        frame = msg.segment.header.frame_id or msg.header.frame_id
        if not self._frame_ok(msg.source_robot_id, frame):
            return
        if self.peer_frames.get(msg.source_robot_id, frame) != frame:
            self.receiver.reset(msg.source_robot_id)   # never mix points of two frames
        result = self.receiver.add_msg(msg)
        if not result.accepted:
            self.diag.dropped("peer update")
            self.get_logger().warning(f"rejected peer trajectory update from '{msg.source_robot_id}': "
                                      f"{result.reason}", throttle_duration_sec=5.0)
            return
        self.peer_frames[msg.source_robot_id] = frame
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
                if self.receiver.known_count(peer) >= self.min_peer_points
                and self.peer_frames.get(peer, "") in ("", self.map.frame_id)]

    def maybe_predict(self) -> None:
        now_s = self.get_clock().now().nanoseconds * 1e-9
        due = self.refresh_due_s is not None and now_s >= self.refresh_due_s
        if (self.pending_since is None and not due) or self.map is None:
            return
        if time.monotonic() - self.last_run < self.min_period_s:
            return
        peers = self.usable_peers()
        inputs = {p: (self.map_version, self.receiver.version(p)) for p in peers}
        key = (self.map_version, tuple((p, inputs[p][1]) for p in peers))
        requested, self.pending_since = self.pending_since, None
        if not peers or (key == self.done_key and not due):
            return
        self.last_run = time.monotonic()
        observed, geometry = self.map.elevation, self.geom
        preds, sources = [], []
        # most recently grown peer first: it wins ties in the fusion rule
        for peer in sorted(peers, key=lambda q: -self.peer_grown_at.get(q, 0.0)):
            xy = self.peer_points(peer)[:, :2]
            pred = self.cache.lookup(peer, inputs[peer], geometry, len(xy), now_s)
            if pred is None:
                pred = predict_windowed(self.predictor, observed, geometry, xy, region_threshold=self.region_threshold)
                self.cache.store(peer, inputs[peer], geometry, len(xy), now_s, pred)
                self.serial += 1
                self.peer_serial[peer] = self.serial
            preds.append(pred)
            sources.append((peer, self.peer_serial[peer]))
        self.done_key = key
        self.refresh_due_s = self.cache.next_refresh_s(inputs)
        published_from = (self.map_version, tuple(sources))
        if published_from == self.published_from:
            return   # the same map and the same predictions as the maps already published (latched)
        fused_from = (observed.shape, tuple(sources))
        if self.peer_fusion is None or self.peer_fusion[0] != fused_from:
            self.peer_fusion = (fused_from, fuse_peers(preds, observed.shape))
        self.publish(apply_observed(observed, self.peer_fusion[1]))
        self.published_from = published_from
        self.predictions_made += 1
        done = time.monotonic()
        self.prediction_ms = (1e3 * (done - self.last_run), 1e3 * (done - (requested or self.last_run)))

    def _report_health(self, health: NodeHealth) -> None:
        health.set("predictions", self.predictions_made)
        health.set("peers", len(self.receiver.peers()))
        if self.prediction_ms is not None:   # wall time: what the robot waits, whatever the clock
            health.set("prediction.compute_ms", round(self.prediction_ms[0], 1))
            health.set("prediction.latency_ms", round(self.prediction_ms[1], 1))

    def publish(self, fused) -> None:
        m = self.map
        stamp = self.get_clock().now().nanoseconds * 1e-9
        self.pub_height.publish(heightmap_to_msg(fused.height, m.resolution_m, stamp, frame_id=m.frame_id,
                                                 confidence=fused.confidence, origin_xy_m=m.origin_xy_m))
        self.pub_map.publish(occupancy_grid_msg(height_occupancy(fused.height), m.resolution_m, stamp,
                                                frame_id=m.frame_id, origin_xy_m=m.origin_xy_m))
        made_from = (self.map_version, self.obstacle_cfg)
        if self.observed_obstacles is None or self.observed_obstacles[0] != made_from:   # once per map
            self.observed_obstacles = (made_from, obstacle_grid(m.elevation, m.resolution_m, self.obstacle_cfg))
        observed_obs = self.observed_obstacles[1]
        self.pub_working.publish(occupancy_grid_msg(
            working_obstacles(observed_obs, fused, self.working_min_conf), m.resolution_m, stamp,
            frame_id=m.frame_id, origin_xy_m=m.origin_xy_m))


def _config_errors() -> tuple[type[BaseException], ...]:
    from ctramp_inference.predictor import ModelLoadError   # imports torch: seconds (not for --help)
    return (ModelLoadError,)


def main(args: list[str] | None = None) -> int:
    return run_node(InferenceNode, "ctramp-inference", args, config_errors=_config_errors)

if __name__ == "__main__":
    sys.exit(main())
