"""The live page's websocket protocol: client messages in, validated (no rclpy).

Client -> server, JSON text frames of at most MAX_CLIENT_MESSAGE_BYTES:
- ``{"type": "select", "robot": "<id>", "layer": "working"|"observed"|"predicted"|"obstacles"}``
  picks the layer shown in that robot's panel (default ``working``);
- ``{"type": "ping", "t": <number>}`` is answered with ``{"type": "pong", "t": <same>}``.
Anything else raises ProtocolError; the server drops the message, logs it (rate-limited) and
answers ``{"type": "error", "message": ...}``; the connection stays open.

Server -> client: ``hello`` (robots, layers, colour bar), ``state`` (ViewerState.snapshot())
and ``map`` (one layer image of one robot as a PNG data URL with its version and stamp).
"""
from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import dataclass
from typing import Callable

MAX_CLIENT_MESSAGE_BYTES = 4096


class ProtocolError(ValueError):
    """A client message that is not part of the protocol."""


@dataclass(frozen=True)
class Select:
    robot: str
    layer: str


@dataclass(frozen=True)
class Ping:
    t: float


def parse_client_message(text: str | bytes, robots: set[str], layers: tuple[str, ...]) -> Select | Ping:
    """One client frame -> a command; ProtocolError says why it is not one."""
    if isinstance(text, bytes):
        raise ProtocolError("binary frames are not part of the protocol")
    if len(text) > MAX_CLIENT_MESSAGE_BYTES:
        raise ProtocolError(f"message of {len(text)} characters exceeds {MAX_CLIENT_MESSAGE_BYTES}")
    try:
        body = json.loads(text)
    except ValueError as exc:
        raise ProtocolError(f"not JSON ({exc.msg})") from None
    if not isinstance(body, dict):
        raise ProtocolError("not a JSON object")
    kind = body.get("type")
    if kind == "select":
        robot, layer = body.get("robot"), body.get("layer")
        if not isinstance(robot, str) or robot not in robots:
            raise ProtocolError(f"select: unknown robot {robot!r}")
        if not isinstance(layer, str) or layer not in layers:
            raise ProtocolError(f"select: unknown layer {layer!r} (one of {', '.join(layers)})")
        return Select(robot, layer)
    if kind == "ping":
        t = body.get("t", 0.0)
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            raise ProtocolError("ping: t must be a finite number")
        return Ping(float(t))
    raise ProtocolError(f"unknown message type {kind!r}")


class RateLimitedLog:
    """Calls ``log(text)`` at most once per ``period_s``; counts what it held back."""

    def __init__(self, log: Callable[[str], None], period_s: float = 5.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.log, self.period_s, self.clock = log, period_s, clock
        self.lock = threading.Lock()
        self.last: float | None = None
        self.suppressed = 0
        self.total = 0

    def __call__(self, text: str) -> bool:
        with self.lock:
            self.total += 1
            now = self.clock()
            if self.last is not None and now - self.last < self.period_s:
                self.suppressed += 1
                return False
            held, self.suppressed, self.last = self.suppressed, 0, now
        self.log(text + (f" ({held} more since the last report)" if held else ""))
        return True
