"""Small rclpy helpers shared by ctramp-record and ctramp-topic (graph queries, QoS matching,
message classes by type name, signal handling without rclpy's handlers)."""
from __future__ import annotations

import importlib
import signal
from typing import Callable

from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)

HIDDEN_DEFAULT_EXCLUDES = ("/rosout", "/parameter_events")


def message_class(msgtype: str) -> type:
    """'pkg/msg/Name' -> the generated rclpy message class (ImportError/AttributeError if missing)."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def publisher_qos(node: Node, topic: str) -> list[QoSProfile]:
    return [info.qos_profile for info in node.get_publishers_info_by_topic(topic)]


def matched_subscription_qos(offered: list[QoSProfile], depth: int = 10,
                             durability_override: str | None = None) -> QoSProfile:
    """A subscription QoS that matches every offered publisher QoS, like ros2 bag record:
    reliable only when all publishers are reliable, transient_local only when all offer it."""
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    if durability_override is not None:
        latched = durability_override == "transient_local"
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _qos_time(duration) -> QosTime:
    ns = int(getattr(duration, "nanoseconds", 0))
    ns = min(max(ns, 0), 2147483647 * 10**9 + 999_999_999)
    return QosTime(ns // 10**9, ns % 10**9)


def _enum(cls, value, default):
    try:
        return cls(int(value))
    except (ValueError, TypeError):
        return default


def to_rosbags_qos(q: QoSProfile) -> Qos:
    """rclpy QoSProfile -> rosbags Qos (the rmw enum values coincide)."""
    return Qos(
        _enum(QosHistory, q.history, QosHistory.UNKNOWN), int(q.depth),
        _enum(QosReliability, q.reliability, QosReliability.UNKNOWN),
        _enum(QosDurability, q.durability, QosDurability.UNKNOWN),
        _qos_time(q.deadline), _qos_time(q.lifespan),
        _enum(QosLiveliness, q.liveliness, QosLiveliness.UNKNOWN),
        _qos_time(q.liveliness_lease_duration), bool(q.avoid_ros_namespace_conventions))


class StopFlag:
    """Turns SIGINT / SIGTERM into a flag the spin loop polls, so shutdown is orderly
    (rclpy's own handlers are not installed by the tools)."""

    def __init__(self) -> None:
        self.stop = False
        self.signal_name = ""
        self._previous: dict[int, Callable] = {}

    def install(self) -> "StopFlag":
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, _frame) -> None:
        self.stop = True
        self.signal_name = signal.Signals(signum).name

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
