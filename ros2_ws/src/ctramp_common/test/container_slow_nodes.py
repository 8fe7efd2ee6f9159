"""A node module slow to import and a node slow to build, like the inference node (torch, model load).

Imported by ctramp_common.container on its loader thread (``"background": true``). SlowNode
prints `loading <name>`, then waits until a TickerNode of its process has ticked (at most
`load_s` seconds: a container that built it before spinning the ticker waits that long), sleeps
`hold_s` seconds more and prints `up <name> after the tick` or `up <name> before any tick`;
`fail:=config` raises LoadError (declared as its configuration error), `fail:=fault` a RuntimeError."""
from __future__ import annotations

import time

from rclpy.node import Node

from container_test_nodes import TICKED

time.sleep(0.5)   # a slow import


class LoadError(Exception):
    """The slow node's configuration error (the inference node's ModelLoadError)."""


class SlowNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("slow", **kwargs)
        load_s = self.declare_parameter("load_s", 30.0).value
        fail = self.declare_parameter("fail", "").value
        hold_s = self.declare_parameter("hold_s", 0.0).value
        name = self.get_fully_qualified_name()
        print(f"loading {name}", flush=True)
        ticked = TICKED.wait(load_s)
        time.sleep(hold_s)
        if fail == "config":
            raise LoadError("weights in /nowhere are missing")
        if fail == "fault":
            raise RuntimeError("the slow node gives up")
        print(f"up {name} {'after the tick' if ticked else 'before any tick'}", flush=True)

    def on_shutdown(self) -> None:
        print(f"shutdown {self.get_fully_qualified_name()}", flush=True)
