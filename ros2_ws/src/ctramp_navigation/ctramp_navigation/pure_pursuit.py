"""Pure-pursuit path follower for a differential-drive robot -> (v, w).

Rotates in place when the carrot is far off the heading, caps speed by curvature (so the
yaw-rate limit is respected without leaving the path) and slows down near the goal.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PurePursuitConfig:
    lookahead_m: float = 0.9
    cruise_speed_mps: float = 1.0
    max_speed_mps: float = 2.0              # Jackal top speed; cruise is clipped to it
    min_speed_mps: float = 0.15             # slowest forward speed while tracking
    max_yaw_rate_rps: float = 2.0
    rotate_in_place_rad: float = math.radians(60.0)
    rotate_gain: float = 2.0                # w = gain * heading error while rotating in place
    slow_down_radius_m: float = 1.5         # speed ramps down linearly inside this goal distance
    max_accel_mps2: float = 2.0             # forward speed change limit per control step

    def validate(self) -> None:
        if self.lookahead_m <= 0.0:
            raise ValueError(f"lookahead_m must be > 0, got {self.lookahead_m}")
        if not 0.0 < self.cruise_speed_mps:
            raise ValueError(f"cruise_speed_mps must be > 0, got {self.cruise_speed_mps}")
        if self.max_speed_mps <= 0.0 or self.max_yaw_rate_rps <= 0.0:
            raise ValueError("max_speed_mps and max_yaw_rate_rps must be > 0")
        if not 0.0 < self.rotate_in_place_rad <= math.pi:
            raise ValueError(f"rotate_in_place_rad must be in (0, pi], got {self.rotate_in_place_rad}")
        if self.min_speed_mps < 0.0 or self.slow_down_radius_m < 0.0 or self.max_accel_mps2 <= 0.0:
            raise ValueError("min_speed_mps, slow_down_radius_m must be >= 0, max_accel_mps2 > 0")


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def closest_index(path_xy: np.ndarray, x: float, y: float, start: int = 0, window: int = 40) -> int:
    """Index of the path point nearest (x, y), searching forward from start (monotone progress)."""
    stop = min(len(path_xy), start + window)
    d2 = (path_xy[start:stop, 0] - x) ** 2 + (path_xy[start:stop, 1] - y) ** 2
    return start + int(np.argmin(d2))


def lookahead_point(path_xy: np.ndarray, x: float, y: float, from_index: int,
                    lookahead_m: float) -> np.ndarray:
    """First point at distance >= lookahead_m from the robot, going along the path from from_index;
    interpolated on the crossing segment, the last point if the path ends sooner."""
    n = len(path_xy)
    prev = path_xy[from_index]
    if math.hypot(prev[0] - x, prev[1] - y) >= lookahead_m:
        return prev
    for k in range(from_index + 1, n):
        p = path_xy[k]
        if math.hypot(p[0] - x, p[1] - y) >= lookahead_m:
            # solve |prev + t (p - prev) - robot| = L for t in [0, 1]
            dx, dy = p[0] - prev[0], p[1] - prev[1]
            fx, fy = prev[0] - x, prev[1] - y
            a = dx * dx + dy * dy
            b = 2.0 * (fx * dx + fy * dy)
            c = fx * fx + fy * fy - lookahead_m ** 2
            disc = max(0.0, b * b - 4.0 * a * c)
            t = (-b + math.sqrt(disc)) / (2.0 * a) if a > 0.0 else 1.0
            t = min(1.0, max(0.0, t))
            return np.array([prev[0] + t * dx, prev[1] + t * dy])
        prev = p
    return path_xy[-1]


class PurePursuit:
    """Stateful follower: remembers progress along the current path and the last speed."""

    def __init__(self, cfg: PurePursuitConfig = PurePursuitConfig()) -> None:
        cfg.validate()
        self.cfg = cfg
        self._path: np.ndarray | None = None
        self._index = 0
        self._v_prev = 0.0

    def set_path(self, path_xy: np.ndarray) -> None:
        self._path = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
        self._index = 0

    @property
    def path_index(self) -> int:
        return self._index

    def reset_speed(self) -> None:
        self._v_prev = 0.0

    def compute(self, x: float, y: float, yaw: float, dt_s: float = 0.1) -> tuple[float, float]:
        """(v m/s, w rad/s) towards the lookahead point; (0, 0) without a path."""
        cfg = self.cfg
        path = self._path
        if path is None or len(path) == 0:
            self._v_prev = 0.0
            return 0.0, 0.0
        self._index = closest_index(path, x, y, self._index)
        goal = path[-1]
        dist_goal = math.hypot(goal[0] - x, goal[1] - y)
        target = lookahead_point(path, x, y, self._index, cfg.lookahead_m)
        dx, dy = target[0] - x, target[1] - y
        dist_t = math.hypot(dx, dy)
        if dist_t < 1e-6:
            self._v_prev = 0.0
            return 0.0, 0.0
        alpha = wrap_angle(math.atan2(dy, dx) - yaw)
        if abs(alpha) > cfg.rotate_in_place_rad:
            self._v_prev = 0.0
            w = max(-cfg.max_yaw_rate_rps, min(cfg.max_yaw_rate_rps, cfg.rotate_gain * alpha))
            return 0.0, w
        curvature = 2.0 * math.sin(alpha) / max(dist_t, 1e-3)
        v = min(cfg.cruise_speed_mps, cfg.max_speed_mps)
        if abs(curvature) > 1e-9:
            v = min(v, cfg.max_yaw_rate_rps / abs(curvature))
        if cfg.slow_down_radius_m > 0.0 and dist_goal < cfg.slow_down_radius_m:
            v = min(v, max(cfg.min_speed_mps, v * dist_goal / cfg.slow_down_radius_m))
        v = max(v, min(cfg.min_speed_mps, cfg.cruise_speed_mps))
        v = min(v, self._v_prev + cfg.max_accel_mps2 * max(dt_s, 0.0))
        w = max(-cfg.max_yaw_rate_rps, min(cfg.max_yaw_rate_rps, v * curvature))
        self._v_prev = v
        return v, w
