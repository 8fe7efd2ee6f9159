"""ctramp-relay: the simulated radio between robots (thesis 3.2).

Subscribes every robot's /<id>/trajectory (and /<id>/odom with position_source odom); while two
robots are within comm_range_m of each other it delivers each one's trajectory to the
other on /<id>/peer_trajectories (only trajectories travel, never maps).
Crash recovery: a new subscriber on /<id>/peer_trajectories (a restarted inference node) or a
std_msgs/String "<id>" on /relay/resync makes every link to <id> resend its whole trajectory
(within range rules); a restarted relay rebuilds its stores from the latched trajectories. Link
logic, faults and accounting live in the ctramp_relay core modules; this node only converts
messages and keeps time. Per-link figures go to /relay/diagnostics and to the
log at shutdown.

    ctramp-relay --ros-args -p robot_ids:="[robot1, robot2]" -p comm_range_m:=10.0
"""
from __future__ import annotations

import re
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from ctramp_msgs.msg import PeerTrajectoryUpdate, Trajectory
from ctramp_common.conversions import float32_array, float64_array
from ctramp_common.diagnostics import NodeHealth
from ctramp_common.diagnostics_publisher import DiagnosticsPublisher
from ctramp_common.live_parameters import declare_parameters
from ctramp_common.node_runtime import run_node
from ctramp_common.parameters import specs_from_table
from ctramp_common.qos import PEER_QOS, SENSOR_QOS, TRAJECTORY_QOS
from ctramp_relay import RadioConfig, RadioNetwork, Transmission
from ctramp_relay.network import incarnation_sequence_base


_ROBOT_ID = re.compile(r"[A-Za-z][A-Za-z0-9_]*")

# name -> (default, description); RadioConfig fields keep their names.
_PARAMS: dict[str, tuple[Any, str]] = {
    "robot_ids": (["robot1", "robot2"], "robots on the radio (ignored when num_robots > 0)"),
    "num_robots": (0, "when > 0, robot_ids becomes robot1..robotN"),
    "position_source": ("trajectory", "where robot positions for the range check come from: trajectory (the "
                        "newest point of each accepted /<id>/trajectory message: <= 0.5 s and 0.1 m behind, "
                        "and 2 messages/s instead of 50) | odom (every /<id>/odom message)"),
    "tick_rate_hz": (5.0, "[Hz] radio timer: range check, sends, queue service"),
    "diagnostics_rate_hz": (1.0, "[Hz] /relay/diagnostics publication rate"),
    "comm_range_m": (10.0, "[m] a link opens at distance <= comm_range_m"),
    "hysteresis_m": (0.5, "[m] an open link closes at distance > comm_range_m + hysteresis_m"),
    "drop_probability": (0.0, "[0..1] probability a sent message is lost (its points are resent)"),
    "latency_s": (0.0, "[s] delay between send and arrival"),
    "bandwidth_bytes_per_s": (0.0, "[B/s] per directed link, 0 = unlimited"),
    "bandwidth_burst_s": (1.0, "[s] token bucket depth in seconds of bandwidth"),
    "max_points_per_msg": (2000, "largest number of points in one update (chunking)"),
    "dropout_segments": (Parameter.Type.DOUBLE_ARRAY, "flat [start_frac, end_frac, ...] of the trajectory "
                                                      "never sent on a link (fractions of its length at first "
                                                      "contact); unset = none"),
    "dropout_probability": (0.0, "[0..1] chance each block of dropout_block_points is never recorded"),
    "dropout_block_points": (50, "points per random-dropout block"),
    "max_trajectory_points": (100000, "longer trajectories are rejected as malformed"),
    "heightmap_width_cells": (256, "heightmap size used for the map-sharing byte comparison"),
    "heightmap_height_cells": (256, "heightmap size used for the map-sharing byte comparison"),
    "heightmap_layers": (1, "float32 layers (1..3) of that heightmap"),
    "seed": (0, "seed of the fault model (drops, random dropout)"),
}
_LIVE = {"dynamic": True}
# what may change while the relay runs (ros2 param set) and the values each parameter takes
_RULES: dict[str, dict[str, Any]] = {
    "num_robots": {"ge": 0},
    "position_source": {"choices": ("trajectory", "odom")},
    "tick_rate_hz": {**_LIVE, "gt": 0.0, "le": 100.0},
    "diagnostics_rate_hz": {**_LIVE, "gt": 0.0, "le": 100.0},
    "comm_range_m": {**_LIVE, "gt": 0.0},
    "hysteresis_m": {**_LIVE, "ge": 0.0},
    "drop_probability": {**_LIVE, "ge": 0.0, "le": 1.0},
    "latency_s": {**_LIVE, "ge": 0.0},
    "bandwidth_bytes_per_s": {**_LIVE, "ge": 0.0},
    "bandwidth_burst_s": {**_LIVE, "gt": 0.0},
    "max_points_per_msg": {**_LIVE, "ge": 1},
    "dropout_segments": {"check": lambda v: "needs start/end pairs" if len(v) % 2 else ""},
    "dropout_probability": {"ge": 0.0, "le": 1.0},
    "dropout_block_points": {"ge": 1},
    "max_trajectory_points": {"ge": 1},
    "heightmap_width_cells": {"ge": 1},
    "heightmap_height_cells": {"ge": 1},
    "heightmap_layers": {"ge": 1, "le": 3},
}
_RADIO_FIELDS = ("comm_range_m", "hysteresis_m", "drop_probability", "latency_s", "bandwidth_bytes_per_s",
                 "bandwidth_burst_s", "max_points_per_msg", "dropout_probability", "dropout_block_points",
                 "max_trajectory_points", "heightmap_width_cells", "heightmap_height_cells", "heightmap_layers",
                 "seed")


def update_msg(tx: Transmission, stamp: Any, frame_id: str) -> PeerTrajectoryUpdate:
    """PeerTrajectoryUpdate carrying one radio transmission."""
    msg = PeerTrajectoryUpdate()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.source_robot_id = tx.source_robot_id
    msg.destination_robot_id = tx.destination_robot_id
    msg.sequence = tx.sequence
    msg.total_points = tx.total_points
    msg.full = tx.full
    seg = msg.segment
    seg.header.stamp = stamp
    seg.header.frame_id = frame_id
    seg.robot_id = tx.source_robot_id
    seg.first_index = tx.first_index
    seg.stamps, seg.x, seg.y, seg.z = (float64_array(tx.stamps), float32_array(tx.x),
                                       float32_array(tx.y), float32_array(tx.z))
    return msg


def _radio_config(p: dict[str, Any]) -> RadioConfig:
    """The radio config of the relay's parameters; ValueError naming the bad one."""
    segs = list(p["dropout_segments"] or [])  # declared by type only: None when unset
    try:
        return RadioConfig(**{k: p[k] for k in _RADIO_FIELDS},
                           dropout_segments_frac=tuple(zip(segs[0::2], segs[1::2])))
    except ValueError as exc:
        text = str(exc).replace("dropout_segments_frac", "dropout_segments")
        raise ValueError(f"invalid relay parameter: {text}") from exc


class RelayNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("relay", **kwargs)
        self.params = declare_parameters(self, specs_from_table(_PARAMS, _RULES), apply=self._apply_parameters)
        p = self.params.values
        self.robot_ids = ([f"robot{k}" for k in range(1, p["num_robots"] + 1)] if p["num_robots"] > 0
                          else list(p["robot_ids"]))
        for rid in self.robot_ids:
            if not _ROBOT_ID.fullmatch(rid):
                raise ValueError(f"parameter robot_ids: {rid!r} is not a valid robot id (letters, digits, _)")
        self.positions_from_trajectory = p["position_source"] == "trajectory"
        cfg = _radio_config(p)
        self.network = RadioNetwork(self.robot_ids, cfg, incarnation_sequence_base(time.time()))
        self.rejected: dict[str, int] = {r: 0 for r in self.robot_ids}
        self.serialized_bytes = {link: 0 for link in self.network.links}
        self._peer_pubs = {r: self.create_publisher(
            PeerTrajectoryUpdate, f"/{r}/peer_trajectories", PEER_QOS,
            event_callbacks=PublisherEventCallbacks(matched=lambda info, r=r: self._on_matched(r, info)))
            for r in self.robot_ids}
        self.create_subscription(String, "/relay/resync", self._on_resync_request, 10)
        for r in self.robot_ids:
            self.create_subscription(Trajectory, f"/{r}/trajectory",
                                     lambda msg, r=r: self._on_trajectory(r, msg), TRAJECTORY_QOS)
            if not self.positions_from_trajectory:
                self.create_subscription(Odometry, f"/{r}/odom", lambda msg, r=r: self._on_odom(r, msg),
                                         SENSOR_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/relay/diagnostics", 10)
        # the relay's own health on /diagnostics (inputs per robot: optional, a parked robot's
        # trajectory does not change); the per-link figures stay on /relay/diagnostics
        self.diag = DiagnosticsPublisher(self, "relay", "relay", on_report=self._report_health)
        self._tick_timer = self.create_timer(1.0 / p["tick_rate_hz"], self._tick)
        self._diag_timer = self.create_timer(1.0 / p["diagnostics_rate_hz"], self._publish_diagnostics)
        self.get_logger().info(f"relaying trajectories between {self.robot_ids} within {cfg.comm_range_m} m")

    def _apply_parameters(self, p: dict[str, Any], changed: dict[str, Any]) -> None:
        """A live change: the radio takes its new config at once, a new rate restarts its timer."""
        self.network.reconfigure(_radio_config(p))
        if "tick_rate_hz" in changed:
            self.destroy_timer(self._tick_timer)
            self._tick_timer = self.create_timer(1.0 / p["tick_rate_hz"], self._tick)
        if "diagnostics_rate_hz" in changed:
            self.destroy_timer(self._diag_timer)
            self._diag_timer = self.create_timer(1.0 / p["diagnostics_rate_hz"], self._publish_diagnostics)
        self.get_logger().info(f"parameters set: {changed}")

    def _reject(self, robot_id: str, what: str, reason: str) -> None:
        self.rejected[robot_id] += 1
        self.diag.dropped(f"{robot_id} {what}")
        self.get_logger().warning(f"rejected {what} on /{robot_id}: {reason} "
                                  f"({self.rejected[robot_id]} rejected so far)", throttle_duration_sec=5.0)

    def _on_trajectory(self, robot_id: str, msg: Trajectory) -> None:
        self.diag.received(f"/{robot_id}/trajectory")
        result = self.network.update_trajectory(robot_id, msg.first_index, msg.stamps, msg.x, msg.y, msg.z,
                                                claimed_robot_id=msg.robot_id)
        if not result.accepted:
            self._reject(robot_id, "trajectory", result.reason)
        elif self.positions_from_trajectory and len(msg.x):
            self.network.update_position(robot_id, float(msg.x[-1]), float(msg.y[-1]))  # finite: accepted

    def _on_matched(self, robot_id: str, info: Any) -> None:
        if info.total_count_change > 0:  # a new receiver: it holds nothing yet
            self._resync(robot_id, f"new subscriber on /{robot_id}/peer_trajectories")

    def _on_resync_request(self, msg: String) -> None:
        rid = msg.data.strip()
        if rid not in self._peer_pubs:
            self.get_logger().warning(f"ignored resync request for {rid[:40]!r}: not one of {self.robot_ids}",
                                      throttle_duration_sec=5.0)
            return
        self._resync(rid, "resync requested on /relay/resync")

    def _resync(self, robot_id: str, why: str) -> None:
        n = self.network.resync(robot_id)
        if n:
            self.get_logger().info(f"{why}: resending {n} trajectory points to {robot_id}")

    def _on_odom(self, robot_id: str, msg: Odometry) -> None:
        self.diag.received(f"/{robot_id}/odom")
        pos = msg.pose.pose.position
        reason = self.network.update_position(robot_id, pos.x, pos.y)
        if reason:
            self._reject(robot_id, "odom", reason)

    def _tick(self) -> None:
        now = self.get_clock().now()
        stamp = now.to_msg()
        listening = [rid for rid, pub in self._peer_pubs.items() if pub.get_subscription_count() > 0]
        for tx in self.network.tick(now.nanoseconds * 1e-9, listening):
            msg = update_msg(tx, stamp, self.network.config.frame_id)
            self.serialized_bytes[(tx.source_robot_id, tx.destination_robot_id)] += len(serialize_message(msg))
            self._peer_pubs[tx.destination_robot_id].publish(msg)

    def link_figures(self, src: str, dst: str) -> dict[str, Any]:
        figures = self.network.link_report(src, dst)
        figures["bytes_delivered_serialized"] = self.serialized_bytes[(src, dst)]
        figures["source_rejected_messages"] = self.rejected[src]
        return figures

    def _publish_diagnostics(self) -> None:
        out = DiagnosticArray()
        out.header.stamp = self.get_clock().now().to_msg()
        for src, dst in self.network.links:
            figures = self.link_figures(src, dst)
            status = DiagnosticStatus(name=f"relay: {src} -> {dst}", hardware_id=f"{src}->{dst}")
            status.level = DiagnosticStatus.WARN if figures["source_rejected_messages"] else DiagnosticStatus.OK
            status.message = "in range" if figures["in_range"] else "out of range"
            status.values = [KeyValue(key=k, value=str(v)) for k, v in figures.items()]
            out.status.append(status)
        self._diag_pub.publish(out)

    def _report_health(self, health: NodeHealth) -> None:
        links = self.network.links
        health.set("links", len(links))
        health.set("links_in_range", sum(bool(self.network.in_range(src, dst)) for src, dst in links))
        health.set("messages_delivered", sum(link.stats.messages_delivered for link in links.values()))

    def summary(self) -> str:
        lines = []
        for src, dst in self.network.links:
            f = self.link_figures(src, dst)
            lines.append(f"{src}->{dst}: {f['messages_delivered']}/{f['messages_sent']} messages delivered, "
                         f"{f['points_delivered_distinct']}/{f['source_points']} points held, "
                         f"{f['bytes_sent_estimated']} B sent ({f['bytes_delivered_serialized']} B delivered, "
                         f"serialized) vs {f['heightmap_equivalent_bytes']} B as heightmaps")
        return "relay totals: " + "; ".join(lines)

    def on_shutdown(self) -> None:
        self.get_logger().info(self.summary())


def main(args: list[str] | None = None) -> int:
    return run_node(RelayNode, "ctramp-relay", args)

if __name__ == "__main__":
    sys.exit(main())
