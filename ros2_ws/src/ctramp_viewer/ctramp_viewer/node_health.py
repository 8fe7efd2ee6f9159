"""Each node's newest /diagnostics level, as the live page shows it (no rclpy).

The stack's nodes publish one DiagnosticStatus a second named ``"<node>: <what>"`` with
``hardware_id`` = the robot (ctramp_common.diagnostics_publisher); other publishers of
/diagnostics (a real LiDAR driver's) are shown the same way. A status not heard again for
STALE_AFTER_S is shown STALE, as diagnostic_aggregator does with its default 5 s timeout.
At most MAX_ENTRIES are kept (the least recently heard goes first), so a flood of names cannot
grow the page.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from ctramp_common.diagnostics import ERROR, LEVEL_NAMES, STALE

STALE_AFTER_S = 5.0
MAX_ENTRIES = 64
MAX_MESSAGE_CHARS = 300


@dataclass(frozen=True)
class NodeLevel:
    name: str
    hardware_id: str
    level: int
    message: str
    heard_s: float      # wall (monotonic) time it was heard


def level_of(raw: bytes | int) -> int:
    """DiagnosticStatus.level (a byte in rclpy) -> int; anything unknown counts as ERROR."""
    value = raw[0] if isinstance(raw, (bytes, bytearray)) and len(raw) == 1 else raw
    return value if isinstance(value, int) and 0 <= value < len(LEVEL_NAMES) else ERROR


class NodeLevels:
    """Thread-safe table: the ROS side calls ``update``, the page's snapshot calls ``to_json``."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._by_name: dict[str, NodeLevel] = {}

    def update(self, name: str, hardware_id: str, level: int, message: str, wall_s: float | None = None) -> bool:
        """Take one status; True when what the page shows changed (a new node or another level)."""
        entry = NodeLevel(name[:MAX_MESSAGE_CHARS], hardware_id[:MAX_MESSAGE_CHARS], int(level),
                          message[:MAX_MESSAGE_CHARS], time.monotonic() if wall_s is None else wall_s)
        with self._lock:
            before = self._by_name.pop(entry.name, None)
            self._by_name[entry.name] = entry     # newest last: the oldest is dropped first
            while len(self._by_name) > MAX_ENTRIES:
                self._by_name.pop(next(iter(self._by_name)))
        return before is None or before.level != entry.level

    def to_json(self, wall_s: float | None = None) -> list[dict]:
        now = time.monotonic() if wall_s is None else wall_s
        with self._lock:
            entries = sorted(self._by_name.values(), key=lambda e: (e.hardware_id, e.name))
        return [{"name": e.name, "hardware_id": e.hardware_id, "message": e.message,
                 "level": LEVEL_NAMES[STALE if now - e.heard_s > STALE_AFTER_S else e.level]} for e in entries]
