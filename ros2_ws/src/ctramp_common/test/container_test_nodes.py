"""Tiny nodes for the container tests (imported by ctramp_common.container in a child process)."""
from __future__ import annotations

import threading

from rclpy.node import Node
from std_msgs.msg import String

TICKED = threading.Event()   # set by TickerNode's first timer callback (container_slow_nodes waits on it)


class TalkerNode(Node):
    """Publishes `chatter` every 50 ms; prints its name and `greeting` parameter once."""

    def __init__(self, **kwargs) -> None:
        super().__init__("talker", **kwargs)
        greeting = self.declare_parameter("greeting", "hello").value
        self.pub = self.create_publisher(String, "chatter", 10)
        self.create_timer(0.05, lambda: self.pub.publish(String(data=greeting)))
        print(f"up {self.get_fully_qualified_name()} greeting={greeting}", flush=True)

    def on_shutdown(self) -> None:
        print(f"shutdown {self.get_fully_qualified_name()}", flush=True)


class FaultyNode(Node):
    """Raises from its timer callback on the third tick."""

    def __init__(self, **kwargs) -> None:
        super().__init__("faulty", **kwargs)
        self.ticks = 0
        self.create_timer(0.05, self._tick)

    def _tick(self) -> None:
        self.ticks += 1
        if self.ticks >= 3:
            raise RuntimeError("faulty node gives up")


class MisconfiguredNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("misconfigured", **kwargs)
        raise ValueError("invalid parameter 'rate_hz': must be > 0")


class SimClockNode(Node):
    """Prints its node clock once it reads sim time (use_sim_time:=true)."""

    def __init__(self, **kwargs) -> None:
        from rclpy.clock import Clock, ClockType

        super().__init__("sim_clock", **kwargs)
        self.create_timer(0.05, self._report, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _report(self) -> None:
        now = self.get_clock().now().nanoseconds
        if now > 0:
            print(f"clock {self.get_fully_qualified_name()} {now}", flush=True)


class TickerNode(Node):
    """Prints `tick <name>` on its first timer callback (so it runs on the executor) and sets TICKED."""

    def __init__(self, **kwargs) -> None:
        super().__init__("ticker", **kwargs)
        self.timer = self.create_timer(0.05, self._tick)

    def _tick(self) -> None:
        print(f"tick {self.get_fully_qualified_name()}", flush=True)
        self.timer.cancel()
        TICKED.set()

    def on_shutdown(self) -> None:
        print(f"shutdown {self.get_fully_qualified_name()}", flush=True)
