"""The navigator's stuck detection and recovery, for one goal.

Stuck: less than stuck_min_progress_m of motion in stuck_timeout_s. A recovery marks the spot
the robot was heading for as a virtual obstacle for this goal (the costmap gets it from marks),
backs up for backup_duration_s unless that would reverse into a known obstacle or off the map,
then rotates towards the goal side for rotate_duration_s, so the replanned path starts roughly
ahead. The navigator skips the goal once a recovery would be more than max_recoveries_per_goal.
Plain Python, no rclpy; the navigator owns the state machine (ACTIVE <-> RECOVERING).
"""
from __future__ import annotations

import math
from collections.abc import Sequence

from ctramp_navigation.navigator_config import NavigatorConfig
from ctramp_navigation.navigator_maps import NavigatorMaps
from ctramp_navigation.pure_pursuit import wrap_angle


class StuckRecovery:
    """Per-goal state: recoveries so far, virtual obstacles, the recovery under way, progress reference."""

    def __init__(self) -> None:
        self.recoveries = 0
        self.marks: list[tuple[float, float]] = []
        self.recovery: tuple[float, float] | None = None  # (t_start, backup duration)
        self.ref: tuple[float, float, float] | None = None  # (x, y, t) of the last progress

    def is_stuck(self, cfg: NavigatorConfig, x: float, y: float, t_s: float) -> bool:
        rx, ry, rt = self.ref
        if math.hypot(x - rx, y - ry) >= cfg.stuck_min_progress_m:
            self.ref = (x, y, t_s)
            return False
        return t_s - rt > cfg.stuck_timeout_s

    def start(self, cfg: NavigatorConfig, maps: NavigatorMaps, x: float, y: float, yaw: float,
              t_s: float) -> bool:
        """Begin a recovery at t_s; False (and nothing begun) when it would be one too many."""
        self.recoveries += 1
        if self.recoveries > cfg.max_recoveries_per_goal:
            return False
        # where the robot was trying to go is probably blocked: mark it for this goal
        if cfg.stuck_mark_radius_m > 0.0:
            d = cfg.costmap.robot_radius_m + cfg.stuck_mark_radius_m
            self.marks.append((x + d * math.cos(yaw), y + d * math.sin(yaw)))
        backup = cfg.backup_duration_s
        if maps.obstacle is not None and backup > 0.0:
            back = cfg.costmap.robot_radius_m + cfg.backup_speed_mps * backup
            if maps.blocked(x - back * math.cos(yaw), y - back * math.sin(yaw)):
                backup = 0.0  # never reverse into a known obstacle or off the map
        self.recovery = (t_s, backup)
        return True

    def cmd(self, cfg: NavigatorConfig, goal_xy: Sequence[float], x: float, y: float, yaw: float, t_s: float
            ) -> tuple[float, float] | None:
        """(v, w) of the recovery under way; None once it is over (progress counts from now)."""
        t0, backup = self.recovery
        el = t_s - t0
        if el < backup:
            return -cfg.backup_speed_mps, 0.0
        if el < backup + cfg.rotate_duration_s:
            # turn towards the goal side, so the replanned path starts roughly ahead
            err = wrap_angle(math.atan2(goal_xy[1] - y, goal_xy[0] - x) - yaw)
            return 0.0, cfg.rotate_speed_rps * (1.0 if err >= 0.0 else -1.0)
        self.recovery = None
        self.ref = (x, y, t_s)
        return None
