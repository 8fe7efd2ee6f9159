"""A node's health as /diagnostics reports it (plain Python, no rclpy; the ROS side is
ctramp_common.diagnostics_publisher).

A node keeps one NodeHealth and tells it what happens:
- ``received(input, now_s)``: a message arrived (its rate over the last ``window_s`` and the
  age of the newest are reported as ``<input>.rate_hz``, ``<input>.age_s``, ``<input>.received``);
- ``dropped(reason, now_s)``: an input was refused because it is wrong (a wrong frame, a
  malformed message, odometry missing or too old); counted by reason as ``dropped.<reason>``.
  The node also warns in its log (rate-limited): what is wrong is both logged and counted;
- ``counted(key, n)``: what real sensors always do (no-return points, returns beyond the map,
  an empty sweep sector): counted only, never a level and never a log line;
- ``set(key, value, level)``: any other figure (checkpoint state, prediction latency).

Levels (the byte values of diagnostic_msgs/DiagnosticStatus; a report's level is the worst):
- a required input is OK while its newest message is at most ``warn_after_s`` old, WARN when
  older, ERROR when older than ``error_after_s``. Before the first message it is WARN
  ("waiting for ...") for ``error_after_s`` after the node started, ERROR after that. An
  optional input (a peer's trajectory, a command) reports rate and age, never a level;
- a drop within the last ``window_s`` is WARN; older drops stay counted, at OK;
- a key set with a level (a checkpoint that cannot be written) adds that level.

Time is the caller's: ``now_s`` is the node's clock (sim time under use_sim_time, so rates are
per sim second and a paused sim ages nothing). A clock at 0 (use_sim_time before the first
/clock) has not started: the report is WARN "waiting for the clock". A clock that went back by
more than CLOCK_RESET_S (a new sim run, a bag played again) restarts the windows; counts stay.
"""
from __future__ import annotations

import math
import re
from collections import deque
from dataclasses import dataclass, field

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = ("OK", "WARN", "ERROR", "STALE")
DEFAULT_WINDOW_S = 5.0
CLOCK_RESET_S = 1.0


def level_name(level: int) -> str:
    return LEVEL_NAMES[level] if 0 <= level < len(LEVEL_NAMES) else f"level {level}"


def key_of(text: str) -> str:
    """A reason as a KeyValue key: 'cloud frame' -> 'cloud_frame'."""
    return re.sub(r"[^0-9a-z]+", "_", text.strip().lower()).strip("_") or "unnamed"


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return "nan" if not math.isfinite(value) else f"{value:.3f}".rstrip("0").rstrip(".")
    return str(value)


@dataclass(frozen=True)
class InputThresholds:
    """[s] age of an input's newest message beyond which it is WARN, then ERROR."""
    warn_after_s: float
    error_after_s: float
    required: bool = True

    def __post_init__(self) -> None:
        if not 0.0 < self.warn_after_s <= self.error_after_s < math.inf:
            raise ValueError(f"need 0 < warn_after_s <= error_after_s < inf, got "
                             f"{self.warn_after_s}, {self.error_after_s}")


@dataclass
class _Input:
    thresholds: InputThresholds
    arrivals: deque = field(default_factory=deque)   # node-clock times within the window
    last_s: float | None = None
    total: int = 0


@dataclass(frozen=True)
class Report:
    level: int
    message: str
    values: list[tuple[str, str]]


class NodeHealth:
    """What one node received, dropped and counted, and the level that follows (see module doc)."""

    def __init__(self, window_s: float = DEFAULT_WINDOW_S) -> None:
        if not window_s > 0:
            raise ValueError(f"window_s must be > 0, got {window_s}")
        self.window_s = float(window_s)
        self.started_s: float | None = None
        self._latest_s = -math.inf
        self._inputs: dict[str, _Input] = {}
        self.drops: dict[str, int] = {}
        self._last_drop_s: dict[str, float] = {}
        self.counts: dict[str, int] = {}
        self._values: dict[str, tuple[str, int, str]] = {}

    # -- what happens -------------------------------------------------------------------------
    def add_input(self, name: str, warn_after_s: float, error_after_s: float, required: bool = True) -> None:
        self._inputs[name] = _Input(InputThresholds(warn_after_s, error_after_s, required))

    def received(self, name: str, now_s: float) -> None:
        inp = self._inputs.get(name)
        if inp is None:   # an input not declared: optional (its thresholds are never used)
            inp = self._inputs[name] = _Input(InputThresholds(1.0, 1.0, required=False))
        inp.total += 1
        if self._clock(now_s):
            inp.last_s = now_s
            inp.arrivals.append(now_s)
            self._prune(inp, now_s)

    def dropped(self, reason: str, now_s: float, n: int = 1) -> None:
        key = key_of(reason)
        self.drops[key] = self.drops.get(key, 0) + n
        if self._clock(now_s):
            self._last_drop_s[key] = now_s

    def counted(self, key: str, n: int = 1) -> None:
        self.counts[key] = self.counts.get(key, 0) + int(n)

    def set(self, key: str, value: object, level: int = OK, message: str = "") -> None:
        """A figure to report; a level above OK (with its message) joins the report's level."""
        self._values[key] = (_fmt(value), int(level), message)

    # -- time ---------------------------------------------------------------------------------
    def _clock(self, now_s: float) -> bool:
        """False while the clock has not started; restarts the windows when it went back."""
        if not now_s > 0:
            return False
        if now_s < self._latest_s - CLOCK_RESET_S:
            self.started_s = None
            self._last_drop_s.clear()
            for inp in self._inputs.values():
                inp.arrivals.clear()
                inp.last_s = None
        elif now_s < self._latest_s:
            now_s = self._latest_s
        self._latest_s = now_s
        if self.started_s is None:
            self.started_s = now_s
        return True

    def _prune(self, inp: _Input, now_s: float) -> None:
        edge = now_s - self.window_s
        while inp.arrivals and inp.arrivals[0] <= edge:
            inp.arrivals.popleft()

    # -- reading ------------------------------------------------------------------------------
    def rate_hz(self, name: str, now_s: float) -> float:
        """Messages per second of node clock over the last window_s (or since the start)."""
        inp = self._inputs[name]
        if not self._clock(now_s):
            return 0.0
        self._prune(inp, now_s)
        span = min(self.window_s, now_s - self.started_s)
        return len(inp.arrivals) / span if span > 0 else 0.0

    def age_s(self, name: str, now_s: float) -> float | None:
        """Seconds since the newest message of that input; None when none (or no clock) yet."""
        last = self._inputs[name].last_s
        return None if last is None or not self._clock(now_s) else max(0.0, now_s - last)

    def _input_problem(self, name: str, inp: _Input, now_s: float) -> tuple[int, str]:
        th = inp.thresholds
        if not th.required:
            return OK, ""
        age = self.age_s(name, now_s)
        if age is None:
            waited = now_s - self.started_s
            if waited > th.error_after_s:
                return ERROR, f"no {name} in {waited:.0f} s"
            return WARN, f"waiting for {name}"
        if age > th.error_after_s:
            return ERROR, f"{name} stopped {age:.1f} s ago"
        if age > th.warn_after_s:
            return WARN, f"{name} late: last {age:.1f} s ago"
        return OK, ""

    def report(self, now_s: float) -> Report:
        """Level, message (the problems, worst first; 'OK' when none) and every figure."""
        values: list[tuple[str, str]] = []
        problems: list[tuple[int, str]] = []
        running = self._clock(now_s)
        if not running:
            problems.append((WARN, "waiting for the clock"))
        for name, inp in self._inputs.items():
            rate = self.rate_hz(name, now_s) if running else 0.0
            age = self.age_s(name, now_s) if running else None
            values += [(f"{name}.rate_hz", _fmt(rate)), (f"{name}.age_s", "never" if age is None else _fmt(age)),
                       (f"{name}.received", str(inp.total))]
            if running:
                problems.append(self._input_problem(name, inp, now_s))
        for key, n in sorted(self.drops.items()):
            values.append((f"dropped.{key}", str(n)))
            last = self._last_drop_s.get(key)
            if running and last is not None and now_s - last <= self.window_s:
                problems.append((WARN, f"dropped {key.replace('_', ' ')} ({n} so far)"))
        values += [(key, str(n)) for key, n in sorted(self.counts.items())]
        for key, (text, level, message) in self._values.items():
            values.append((key, text))
            if level > OK:
                problems.append((level, message or f"{key}: {text}"))
        problems = sorted((p for p in problems if p[0] > OK), key=lambda p: -p[0])
        level = problems[0][0] if problems else OK
        return Report(level, "; ".join(text for _, text in problems) or "OK", values)
