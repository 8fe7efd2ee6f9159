"""The ROS side of ctramp_common.diagnostics: a node's NodeHealth on /diagnostics at 1 Hz.

One diagnostic_msgs/DiagnosticStatus per node, as diagnostic_updater publishes them:
``name = "<node's fully qualified name>: <what>"`` (e.g. ``/robot1/elevation_mapping: mapping``),
``hardware_id`` = the robot (``robot1``; ``sim``, ``relay``, ``viewer``, ``recorder`` for the
global nodes), level, message and the figures as KeyValues. Topic ``/diagnostics`` (absolute, as
rqt_robot_monitor and diagnostic_aggregator expect), DIAGNOSTICS_QOS (reliable, volatile,
keep-last 10).

The 1 Hz timer runs on the steady (wall) clock: a timer on sim time stops with /clock (a paused
sim, a bag that ended), and the monitor would then mark the node stale instead of hearing that
its inputs stand still. The stamp, the rate windows and the ages use the node's clock (sim time
under use_sim_time), so they agree with the stamps of everything else the node publishes.
"""
from __future__ import annotations

from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from ctramp_common.conversions import s_to_stamp
from ctramp_common.diagnostics import DEFAULT_WINDOW_S, NodeHealth, Report
from ctramp_common.qos import DIAGNOSTICS_QOS

DIAGNOSTICS_TOPIC = "/diagnostics"
PERIOD_S = 1.0


def status_msg(report: Report, name: str, hardware_id: str) -> DiagnosticStatus:
    return DiagnosticStatus(level=bytes([report.level]), name=name, message=report.message,
                            hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=v) for k, v in report.values])


class DiagnosticsPublisher:
    """Owns the node's NodeHealth and publishes it; ``on_report(health)`` runs before each
    publication, for the figures a node sets once a second instead of on every message."""

    def __init__(self, node: Node, what: str, hardware_id: str, *,
                 now_s: Callable[[], float] | None = None,
                 on_report: Callable[[NodeHealth], None] | None = None,
                 window_s: float = DEFAULT_WINDOW_S) -> None:
        self.node = node
        self.health = NodeHealth(window_s)
        self.name = f"{node.get_fully_qualified_name()}: {what}"
        self.hardware_id = hardware_id
        self._now_s = now_s or (lambda: node.get_clock().now().nanoseconds * 1e-9)
        self.on_report = on_report
        self.publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        self.timer = node.create_timer(PERIOD_S, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def now_s(self) -> float:
        return self._now_s()

    # shorthands that read the node's clock
    def add_input(self, name: str, warn_after_s: float, error_after_s: float, required: bool = True) -> None:
        self.health.add_input(name, warn_after_s, error_after_s, required)

    def received(self, name: str) -> None:
        self.health.received(name, self._now_s())

    def dropped(self, reason: str, n: int = 1) -> None:
        self.health.dropped(reason, self._now_s(), n)

    def counted(self, key: str, n: int = 1) -> None:
        self.health.counted(key, n)

    def report(self) -> Report:
        if self.on_report is not None:
            self.on_report(self.health)
        return self.health.report(self._now_s())

    def publish(self) -> None:
        now = self._now_s()
        report = self.report()
        out = DiagnosticArray()
        out.header.stamp = s_to_stamp(max(now, 0.0))
        out.status.append(status_msg(report, self.name, self.hardware_id))
        self.publisher.publish(out)
