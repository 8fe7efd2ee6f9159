"""Waypoint navigator, one per robot: our move_base.

Costmap from the robot's own obstacle map (unknown = free), plus a predicted heightmap with
confidence when one is given (ctramp_navigation.prediction_costmap: observed cells always win)
-> A* -> pure pursuit -> (v, w).
Replans when the map changes (at once if the path became blocked, else at most every
min_replan_interval_s), every replan_period_s, and after recoveries. Stuck (less than
stuck_min_progress_m of motion in stuck_timeout_s): back up, rotate, mark the blocked spot
as a virtual obstacle for this goal, replan. A goal is skipped after max_recoveries_per_goal
recoveries, max_plan_failures consecutive "no path" answers, or goal_timeout_s.

Deterministic: same inputs at the same times give the same commands.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ctramp_common.grid_shift import cell_offset, shifted
from ctramp_navigation.costmap import (Costmap, build_costmap, disc_mask, obstacle_layer_from_elevation,
                                       obstacle_layer_from_grid)
from ctramp_navigation.navigator_config import NavEvent, NavigatorConfig, NavState
from ctramp_navigation import planner_kernels
from ctramp_navigation.planner import PlanResult, path_blocked, plan
from ctramp_navigation.prediction_costmap import (PlanningLayers, PredictionCostConfig,
                                                  costmap_with_prediction, planning_layers)
from ctramp_navigation.pure_pursuit import PurePursuit, wrap_angle

__all__ = ["NavEvent", "Navigator", "NavigatorConfig", "NavState"]


class Navigator:
    """Drives one robot through a waypoint sequence. Feed it maps and poses; read (v, w)."""

    def __init__(self, cfg: NavigatorConfig = NavigatorConfig(),
                 prediction_cfg: PredictionCostConfig = PredictionCostConfig()) -> None:
        cfg.validate()
        prediction_cfg.validate()
        planner_kernels.warm_up()   # compile (or load) the planner's loops now, not at the first plan
        self.cfg = cfg
        self.prediction_cfg = prediction_cfg
        self._follower = PurePursuit(cfg.follower)
        self._waypoints = np.zeros((0, 2))
        self._goal_index = 0
        self._state = NavState.IDLE
        self._events: list[NavEvent] = []
        # map
        self._obstacle: np.ndarray | None = None
        self._unknown: np.ndarray | None = None
        self._resolution_m = 0.0
        self._origin_xy = (0.0, 0.0)
        self._map_version = 0
        self._planned_map_version = -1
        self._checked_map_version = -1   # map version last checked against the current plan
        self._prediction: tuple[np.ndarray, np.ndarray] | None = None  # (height, confidence)
        self._prediction_stamp_s = -math.inf
        self._costmap: Costmap | None = None
        # plan / timers
        self._plan: PlanResult | None = None
        self._last_plan_t = -math.inf
        self._last_fail_t = -math.inf
        self._last_t: float | None = None
        self._stats = {"plans": 0, "plan_failures": 0, "recoveries": 0, "reached": 0,
                       "skipped": 0}
        self._reset_goal_state(None)

    def reconfigure(self, cfg: NavigatorConfig) -> None:
        """Use cfg from the next command on (a live parameter change): new speeds and limits at once,
        and a new plan when the costmap or planner settings changed. ValueError on a bad cfg."""
        cfg.validate()
        replan = cfg.costmap != self.cfg.costmap or cfg.planner != self.cfg.planner
        self.cfg = cfg
        self._follower.cfg = cfg.follower
        if replan:
            self._last_plan_t = -math.inf   # the periodic replan is due now

    # ----------------------------------------------------------------- inputs
    def set_waypoints(self, xy: np.ndarray, loop: bool | None = None) -> None:
        """Replace the waypoint sequence (N, 2) metres in the map frame; restarts at index 0."""
        wp = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if not np.isfinite(wp).all():
            raise ValueError("waypoints must be finite")
        if loop is not None:
            self.cfg = replace(self.cfg, loop=bool(loop))
        self._waypoints = wp.copy()
        self._goal_index = 0
        self._state = NavState.ACTIVE if len(wp) else NavState.IDLE
        self._reset_goal_state(None)

    def progress(self) -> tuple[np.ndarray, int, bool, dict[str, int]]:
        """(waypoints, goal index, finished, counters): what a restarted navigator needs to go on."""
        return (self._waypoints.copy(), self._goal_index, self._state is NavState.FINISHED,
                {k: int(v) for k, v in self._stats.items()})

    def restore_progress(self, waypoints: np.ndarray, goal_index: int, finished: bool,
                         stats: dict[str, int]) -> None:
        """Go on with a route at goal_index (after a restart); ValueError on an inconsistent one."""
        wp = np.asarray(waypoints, np.float64).reshape(-1, 2)
        if not 0 <= int(goal_index) < max(len(wp), 1) or (len(wp) == 0 and goal_index):
            raise ValueError(f"goal index {goal_index} is outside a route of {len(wp)} waypoints")
        if set(stats) != set(self._stats) or any(int(v) < 0 for v in stats.values()):
            raise ValueError(f"counters {sorted(stats)} are not the navigator's {sorted(self._stats)}")
        self.set_waypoints(wp)
        self._goal_index = int(goal_index)
        if finished and len(wp):
            self._state = NavState.FINISHED
        self._stats.update({k: int(v) for k, v in stats.items()})

    def update_map(self, grid: np.ndarray, resolution_m: float,
                   origin_xy: tuple[float, float] = (0.0, 0.0)) -> None:
        """New obstacle layer A[j, i]: 1 obstacle, 0 free, -1/NaN unknown (0..100 also accepted)."""
        if not resolution_m > 0.0:
            raise ValueError(f"resolution_m must be > 0, got {resolution_m}")
        obstacle, unknown = obstacle_layer_from_grid(grid)
        self._set_layers(obstacle, unknown, resolution_m, origin_xy)

    def update_elevation(self, heights: np.ndarray, resolution_m: float,
                         origin_xy: tuple[float, float] = (0.0, 0.0)) -> None:
        """New elevation map heights[j, i] (NaN unknown); obstacles = > 0.6 m above local ground."""
        if not resolution_m > 0.0:
            raise ValueError(f"resolution_m must be > 0, got {resolution_m}")
        obstacle, unknown = obstacle_layer_from_elevation(heights, resolution_m)
        self._set_layers(obstacle, unknown, resolution_m, origin_xy)

    def update_prediction(self, height: np.ndarray, confidence: np.ndarray, stamp_s: float,
                          origin_xy: tuple[float, float] | None = None) -> bool:
        """Predicted heightmap (NaN unknown) + confidence [0..1] made at stamp_s on a grid of the
        map's shape at origin_xy (None: the map's origin). A rolling map may have moved since the
        prediction was made: it is moved onto the map's grid by whole cells (what falls off is lost).

        Returns False (and keeps the prediction in use) when stamp_s is older than the stamp of the
        prediction in use: it was made for a map version already superseded. Raises ValueError
        when there is no map yet, the shapes differ from it, or its origin is not whole cells away.
        """
        if self._obstacle is None:
            raise ValueError("prediction before any map: its grid cannot be checked")
        h, c = np.asarray(height, np.float32), np.asarray(confidence, np.float32)
        if h.shape != self._obstacle.shape or c.shape != self._obstacle.shape:
            raise ValueError(f"prediction {h.shape} / confidence {c.shape} != map {self._obstacle.shape}")
        if stamp_s < self._prediction_stamp_s:
            return False
        moved = self._on_map_grid(h, c, self._origin_xy if origin_xy is None else origin_xy)
        if moved is None:
            raise ValueError(f"prediction origin {tuple(origin_xy)} is not whole cells from the map's "
                             f"{self._origin_xy} at {self._resolution_m:g} m")
        self._prediction, self._prediction_stamp_s = moved, float(stamp_s)
        self._map_version += 1
        return True

    def clear_prediction(self) -> None:
        self._prediction, self._prediction_stamp_s = None, -math.inf
        self._map_version += 1

    def _on_map_grid(self, h: np.ndarray, c: np.ndarray, origin_xy: tuple[float, float]
                     ) -> tuple[np.ndarray, np.ndarray] | None:
        """Prediction layers made at origin_xy, on the current map's grid (None: another lattice)."""
        d = cell_offset(origin_xy, self._origin_xy, self._resolution_m)
        if d is None:
            return None
        return (h, c) if d == (0, 0) else (shifted(h, *d, np.nan), shifted(c, *d, 0.0))

    def _set_layers(self, obstacle: np.ndarray, unknown: np.ndarray, resolution_m: float,
                    origin_xy: tuple[float, float]) -> None:
        before = (self._resolution_m, self._origin_xy)
        self._obstacle, self._unknown = obstacle, unknown
        self._resolution_m = float(resolution_m)
        self._origin_xy = (float(origin_xy[0]), float(origin_xy[1]))
        if self._prediction is not None:   # a rolling map moved: the prediction moves with it
            same = self._prediction[0].shape == obstacle.shape and before[0] == self._resolution_m
            moved = self._on_map_grid(*self._prediction, before[1]) if same else None
            if moved is None:
                self._prediction, self._prediction_stamp_s = None, -math.inf  # another grid
            else:
                self._prediction = moved
        self._map_version += 1

    # ---------------------------------------------------------------- control
    def compute_cmd(self, x: float, y: float, yaw: float, t_s: float) -> tuple[float, float]:
        """(v m/s, w rad/s) for the robot at (x, y, yaw) at time t_s (seconds, monotone)."""
        nominal = self.cfg.control_period_s
        dt = nominal if self._last_t is None else min(max(t_s - self._last_t, 0.0), 1.0)
        self._last_t = t_s
        if self._state in (NavState.IDLE, NavState.FINISHED):
            return 0.0, 0.0
        if self._goal_t0 is None:
            self._goal_t0 = t_s
            self._stuck_ref = (x, y, t_s)
        if self._state is NavState.RECOVERING:
            return self._recovery_cmd(x, y, yaw, t_s)
        # goals reached (possibly several in one tick when waypoints are close)
        for _ in range(len(self._waypoints)):  # bounded: with loop=True all may be in reach
            goal = self._waypoints[self._goal_index]
            if math.hypot(goal[0] - x, goal[1] - y) > self.cfg.goal_tolerance_m:
                break
            self._advance("goal_reached", "", t_s, x, y)
            if self._state is not NavState.ACTIVE:
                break
        if self._state is not NavState.ACTIVE:
            return 0.0, 0.0
        if self._obstacle is None:
            self._goal_t0 = t_s  # no map yet: wait, without running the goal's clock
            return 0.0, 0.0
        invalid = self._goal_invalid()
        if invalid:
            self._advance("goal_skipped", invalid, t_s, x, y)
            return 0.0, 0.0
        if self.cfg.goal_timeout_s > 0.0 and t_s - self._goal_t0 > self.cfg.goal_timeout_s:
            self._advance("goal_skipped", "timeout", t_s, x, y)
            return 0.0, 0.0
        if self._needs_replan(x, y, t_s):
            if not self._replan(x, y, t_s):
                self._stuck_ref = (x, y, t_s)
                if self._plan_failures >= self.cfg.max_plan_failures:
                    self._advance("goal_skipped", "no_path", t_s, x, y)
                return 0.0, 0.0
        if self._plan is None:
            return 0.0, 0.0
        if self._is_stuck(x, y, t_s):
            return self._start_recovery(x, y, yaw, t_s)
        return self._follower.compute(x, y, yaw, dt)

    # -------------------------------------------------------------- accessors
    @property
    def state(self) -> NavState:
        return self._state

    @property
    def goal_index(self) -> int:
        return self._goal_index

    @property
    def goal_xy(self) -> tuple[float, float] | None:
        if self._state in (NavState.IDLE, NavState.FINISHED) or not len(self._waypoints):
            return None
        g = self._waypoints[self._goal_index]
        return float(g[0]), float(g[1])

    @property
    def waypoints(self) -> np.ndarray:
        return self._waypoints.copy()

    @property
    def path(self) -> np.ndarray | None:
        """Current smoothed plan (M, 2) in metres, None when there is none."""
        return None if self._plan is None else self._plan.path_xy.copy()

    @property
    def costmap(self) -> Costmap | None:
        """The costmap the last plan (or blocked-path check) used."""
        return self._costmap

    def planning_layers(self) -> PlanningLayers | None:
        """Own map + prediction per the planning rule (no virtual marks); None before any map."""
        if self._obstacle is None:
            return None
        h, c = self._prediction if self._prediction is not None else (None, None)
        return planning_layers(self._obstacle, self._unknown, h, c, self._resolution_m,
                               self.prediction_cfg)

    def current_costmap(self, x: float, y: float) -> Costmap:
        """The costmap a plan from (x, y) would use now (own map, prediction, virtual marks)."""
        if self._obstacle is None:
            raise ValueError("no map yet")
        return self._build_costmap(x, y)

    @property
    def map_geometry(self) -> tuple[float, tuple[float, float]]:
        """(resolution_m, origin_xy) of the current map."""
        return self._resolution_m, self._origin_xy

    @property
    def map_version(self) -> int:
        return self._map_version

    @property
    def stats(self) -> dict:
        return dict(self._stats, recoveries_this_goal=self._recoveries,
                    virtual_obstacles=len(self._marks))

    def pop_events(self) -> list[NavEvent]:
        """Events since the last call, oldest first."""
        ev, self._events = self._events, []
        return ev

    # -------------------------------------------------------------- internals
    def _reset_goal_state(self, t_s: float | None) -> None:
        self._plan = None
        self._follower.set_path(np.zeros((0, 2)))
        self._follower.reset_speed()
        self._plan_failures = 0
        self._recoveries = 0
        self._marks: list[tuple[float, float]] = []
        self._recovery: tuple[float, float] | None = None  # (t_start, backup duration)
        self._goal_t0 = t_s
        self._stuck_ref: tuple[float, float, float] | None = None
        self._last_plan_t = -math.inf
        self._last_fail_t = -math.inf

    def _advance(self, kind: str, reason: str, t_s: float, x: float, y: float) -> None:
        g = self._waypoints[self._goal_index]
        self._events.append(NavEvent(kind, self._goal_index, (float(g[0]), float(g[1])), t_s,
                                     reason))
        self._stats["reached" if kind == "goal_reached" else "skipped"] += 1
        self._goal_index += 1
        if self._goal_index >= len(self._waypoints):
            if self.cfg.loop:
                self._goal_index = 0
            else:
                self._goal_index = len(self._waypoints) - 1
                self._state = NavState.FINISHED
                self._events.append(NavEvent("finished", self._goal_index,
                                             (float(g[0]), float(g[1])), t_s))
        self._reset_goal_state(t_s)
        self._stuck_ref = (x, y, t_s)

    def _build_costmap(self, x: float, y: float) -> Costmap:
        cfg = self.cfg
        obstacle = self._obstacle
        shape = obstacle.shape
        clear = cfg.footprint_clear_radius_m
        footprint = (disc_mask(shape, self._resolution_m, self._origin_xy, x, y, clear)
                     if clear > 0.0 else np.zeros(shape, bool))
        obstacle = obstacle & ~footprint
        marks = np.zeros(shape, bool)
        for mx, my in self._marks:
            marks |= disc_mask(shape, self._resolution_m, self._origin_xy, mx, my,
                               cfg.stuck_mark_radius_m)
        if self._prediction is None:
            cm = build_costmap(obstacle | marks, self._resolution_m, cfg.costmap, self._unknown,
                               self._origin_xy)
        else:
            layers = planning_layers(obstacle, self._unknown, *self._prediction, self._resolution_m,
                                     self.prediction_cfg)
            layers.predicted_obstacle_p[footprint] = 0.0  # the robot stands there: not a wall
            cm = costmap_with_prediction(layers, self._resolution_m, cfg.costmap,
                                         self.prediction_cfg, self._origin_xy, marks)
        # let the robot leave the inflation band it may be sitting in
        cm = cm.with_cleared_disc(x, y, max(clear, cfg.costmap.robot_radius_m))
        self._costmap = cm
        return cm

    def _goal_invalid(self) -> str:
        """'outside_map' / 'in_obstacle' (an observed obstacle with no free cell within the
        planner's goal_search_radius_m) for the current goal, else ''."""
        gx, gy = self._waypoints[self._goal_index]
        ny, nx = self._obstacle.shape
        i = int(math.floor((gx - self._origin_xy[0]) / self._resolution_m))
        j = int(math.floor((gy - self._origin_xy[1]) / self._resolution_m))
        if not (0 <= i < nx and 0 <= j < ny):
            return "outside_map"
        if not self._obstacle[j, i]:
            return ""
        r = max(0, int(round(self.cfg.planner.goal_search_radius_m / self._resolution_m)))
        win = self._obstacle[max(0, j - r):j + r + 1, max(0, i - r):i + r + 1]
        return "in_obstacle" if win.all() else ""

    def _needs_replan(self, x: float, y: float, t_s: float) -> bool:
        if self._plan is None:
            return t_s - self._last_fail_t >= self.cfg.plan_retry_s
        if t_s - self._last_plan_t >= self.cfg.replan_period_s:
            return True
        if self._map_version != self._planned_map_version:
            # Check a new map against the plan once, not at every control tick until the
            # min_replan_interval_s replan: the costmap build is the navigator's main cost.
            if self._map_version != self._checked_map_version:
                self._checked_map_version = self._map_version
                cm = self._build_costmap(x, y)
                if path_blocked(cm, self._plan.path_xy, self._follower.path_index,
                                max(self.cfg.footprint_clear_radius_m,
                                    self.cfg.costmap.robot_radius_m), (x, y)):
                    return True
            return t_s - self._last_plan_t >= self.cfg.min_replan_interval_s
        return False

    def _replan(self, x: float, y: float, t_s: float) -> bool:
        cm = self._build_costmap(x, y)
        self._planned_map_version = self._map_version
        goal = self._waypoints[self._goal_index]
        result = plan(cm, (x, y), (float(goal[0]), float(goal[1])), self.cfg.planner)
        if result is None:
            self._plan = None
            self._follower.set_path(np.zeros((0, 2)))
            self._plan_failures += 1
            self._stats["plan_failures"] += 1
            self._last_fail_t = t_s
            return False
        self._plan = result
        self._plan_failures = 0
        self._stats["plans"] += 1
        self._last_plan_t = t_s
        self._follower.set_path(result.path_xy)
        return True

    def _is_stuck(self, x: float, y: float, t_s: float) -> bool:
        rx, ry, rt = self._stuck_ref
        if math.hypot(x - rx, y - ry) >= self.cfg.stuck_min_progress_m:
            self._stuck_ref = (x, y, t_s)
            return False
        return t_s - rt > self.cfg.stuck_timeout_s

    def _start_recovery(self, x: float, y: float, yaw: float, t_s: float) -> tuple[float, float]:
        cfg = self.cfg
        self._stats["recoveries"] += 1
        self._recoveries += 1
        if self._recoveries > cfg.max_recoveries_per_goal:
            self._advance("goal_skipped", "stuck", t_s, x, y)
            return 0.0, 0.0
        # where the robot was trying to go is probably blocked: mark it for this goal
        if cfg.stuck_mark_radius_m > 0.0:
            d = cfg.costmap.robot_radius_m + cfg.stuck_mark_radius_m
            self._marks.append((x + d * math.cos(yaw), y + d * math.sin(yaw)))
        backup = cfg.backup_duration_s
        if self._obstacle is not None and backup > 0.0:
            back = cfg.costmap.robot_radius_m + cfg.backup_speed_mps * backup
            bx, by = x - back * math.cos(yaw), y - back * math.sin(yaw)
            i = int(math.floor((bx - self._origin_xy[0]) / self._resolution_m))
            j = int(math.floor((by - self._origin_xy[1]) / self._resolution_m))
            ny, nx = self._obstacle.shape
            if not (0 <= i < nx and 0 <= j < ny) or self._obstacle[j, i]:
                backup = 0.0  # never reverse into a known obstacle or off the map
        self._recovery = (t_s, backup)
        self._state = NavState.RECOVERING
        self._plan = None
        self._follower.set_path(np.zeros((0, 2)))
        self._follower.reset_speed()
        return self._recovery_cmd(x, y, yaw, t_s)

    def _recovery_cmd(self, x: float, y: float, yaw: float, t_s: float) -> tuple[float, float]:
        t0, backup = self._recovery
        el = t_s - t0
        if el < backup:
            return -self.cfg.backup_speed_mps, 0.0
        if el < backup + self.cfg.rotate_duration_s:
            # turn towards the goal side, so the replanned path starts roughly ahead
            g = self._waypoints[self._goal_index]
            err = wrap_angle(math.atan2(g[1] - y, g[0] - x) - yaw)
            return 0.0, self.cfg.rotate_speed_rps * (1.0 if err >= 0.0 else -1.0)
        self._state = NavState.ACTIVE
        self._recovery = None
        self._stuck_ref = (x, y, t_s)
        self._last_fail_t = -math.inf
        return 0.0, 0.0  # replans on the next tick
