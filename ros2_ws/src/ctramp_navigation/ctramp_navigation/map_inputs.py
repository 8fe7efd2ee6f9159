"""Checks on the maps the navigator is given, and its goal_status body (plain Python, no rclpy).

A map that passes is safe to plan on; one that fails is ignored with a warning naming why.
A map stamped far ahead of the clock would win over every later map, so it is refused.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

MAX_MAP_AHEAD_S = 5.0  # [s] maps stamped further ahead of this node's clock are ignored


def grid_problem(resolution_m: float, origin_xy: tuple[float, float], width: int, height: int,
                 data: Sequence[int], frame_id: str, expected_frame: str, stamp_s: float,
                 now_s: float, max_ahead_s: float = MAX_MAP_AHEAD_S) -> str:
    """Why an occupancy grid must not be used, or ''. now_s <= 0 means no clock yet (no stamp check)."""
    ox, oy = origin_xy
    if not (math.isfinite(resolution_m) and resolution_m > 0.0 and math.isfinite(ox) and math.isfinite(oy)):
        return f"resolution {resolution_m}, origin ({ox}, {oy}): not finite and positive"
    if width * height != len(data) or not len(data):
        return f"{width}x{height} cells but {len(data)} values"
    if frame_id != expected_frame:
        return f"frame '{frame_id}', expected '{expected_frame}'"
    values = np.asarray(data, dtype=np.int8)
    if ((values < -1) | (values > 100)).any():
        return "cell values outside -1..100"
    if ahead_of_clock(stamp_s, now_s, max_ahead_s):
        return f"stamp {stamp_s:.3f} s is ahead of the clock ({now_s:.3f} s)"
    return ""


def ahead_of_clock(stamp_s: float | None, now_s: float, max_ahead_s: float = MAX_MAP_AHEAD_S) -> bool:
    """True when stamp_s is more than max_ahead_s ahead of a running clock (now_s > 0).

    Before the first /clock nothing can be judged, so an input stamped far in the future may be
    taken then; the node asks this of what it holds once the clock runs and drops such inputs,
    which would otherwise win over every later (true) one for good."""
    return stamp_s is not None and now_s > 0 and stamp_s - now_s > max_ahead_s


def status_body(state: str, goal_index: int, goal_xy: list | None, reason: str, stats: dict[str, Any],
                num_waypoints: int, map_in_use: str | None, task: str, prediction: bool,
                frontiers_reached: int | None, stamp_s: float) -> dict[str, Any]:
    """The JSON object published on goal_status (see docs/interfaces.md)."""
    return {"goal_index": goal_index, "goal_xy": goal_xy, "state": state, "reason": reason,
            "num_waypoints": num_waypoints, "reached": stats["reached"], "skipped": stats["skipped"],
            "recoveries": stats["recoveries"], "map": map_in_use, "task": task, "prediction": prediction,
            "frontiers_reached": frontiers_reached, "stamp_s": round(stamp_s, 3)}
