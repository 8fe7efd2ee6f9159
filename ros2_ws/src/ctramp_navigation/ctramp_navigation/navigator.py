"""Waypoint navigator, one per robot: our move_base.

Costmap from the robot's own obstacle map (unknown = free), plus a predicted heightmap with
confidence when one is given (ctramp_navigation.prediction_costmap: observed cells always win)
-> A* -> pure pursuit -> (v, w).
Replans when the map changes (at once if the path became blocked, else at most every
min_replan_interval_s), every replan_period_s, and after recoveries. Stuck (less than
stuck_min_progress_m of motion in stuck_timeout_s): back up, rotate, mark the blocked spot
as a virtual obstacle for this goal, replan. A goal is skipped after max_recoveries_per_goal
recoveries, max_plan_failures consecutive "no path" answers, or goal_timeout_s.

The map inputs and the costmap they make live in ctramp_navigation.navigator_maps, stuck
detection and recovery in ctramp_navigation.navigator_recovery.
Deterministic: same inputs at the same times give the same commands.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ctramp_navigation.costmap import Costmap
from ctramp_navigation.navigator_config import NavEvent, NavigatorConfig, NavState
from ctramp_navigation.navigator_maps import NavigatorMaps
from ctramp_navigation.navigator_recovery import StuckRecovery
from ctramp_navigation import planner_kernels
from ctramp_navigation.planner import PlanResult, path_blocked, plan
from ctramp_navigation.prediction_costmap import PlanningLayers, PredictionCostConfig
from ctramp_navigation.pure_pursuit import PurePursuit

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
        self._maps = NavigatorMaps()
        self._planned_map_version = -1
        self._checked_map_version = -1   # map version last checked against the current plan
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
        self._maps.update_map(grid, resolution_m, origin_xy)

    def update_elevation(self, heights: np.ndarray, resolution_m: float,
                         origin_xy: tuple[float, float] = (0.0, 0.0)) -> None:
        """New elevation map heights[j, i] (NaN unknown); obstacles = > 0.6 m above local ground."""
        self._maps.update_elevation(heights, resolution_m, origin_xy)

    def update_prediction(self, height: np.ndarray, confidence: np.ndarray, stamp_s: float,
                          origin_xy: tuple[float, float] | None = None) -> bool:
        """Predicted heightmap + confidence made at stamp_s for the map's grid at origin_xy
        (None: the map's); False when older than the one in use (NavigatorMaps.update_prediction)."""
        return self._maps.update_prediction(height, confidence, stamp_s, origin_xy)

    def clear_prediction(self) -> None:
        self._maps.clear_prediction()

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
            self._stuck.ref = (x, y, t_s)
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
        if self._maps.obstacle is None:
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
                self._stuck.ref = (x, y, t_s)
                if self._plan_failures >= self.cfg.max_plan_failures:
                    self._advance("goal_skipped", "no_path", t_s, x, y)
                return 0.0, 0.0
        if self._plan is None:
            return 0.0, 0.0
        if self._stuck.is_stuck(self.cfg, x, y, t_s):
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
        return self._maps.planning_layers(self.prediction_cfg)

    def current_costmap(self, x: float, y: float) -> Costmap:
        """The costmap a plan from (x, y) would use now (own map, prediction, virtual marks)."""
        if self._maps.obstacle is None:
            raise ValueError("no map yet")
        return self._build_costmap(x, y)

    @property
    def map_geometry(self) -> tuple[float, tuple[float, float]]:
        """(resolution_m, origin_xy) of the current map."""
        return self._maps.resolution_m, self._maps.origin_xy

    @property
    def map_version(self) -> int:
        return self._maps.version

    @property
    def stats(self) -> dict:
        return dict(self._stats, recoveries_this_goal=self._stuck.recoveries,
                    virtual_obstacles=len(self._stuck.marks))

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
        self._stuck = StuckRecovery()
        self._goal_t0 = t_s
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
        self._stuck.ref = (x, y, t_s)

    def _build_costmap(self, x: float, y: float) -> Costmap:
        self._costmap = self._maps.build_costmap(x, y, self.cfg, self.prediction_cfg,
                                                 self._stuck.marks)
        return self._costmap

    def _goal_invalid(self) -> str:
        """'outside_map' / 'in_obstacle' (no free cell near it) for the current goal, else ''."""
        gx, gy = self._waypoints[self._goal_index]
        return self._maps.goal_invalid(gx, gy, self.cfg.planner.goal_search_radius_m)

    def _needs_replan(self, x: float, y: float, t_s: float) -> bool:
        if self._plan is None:
            return t_s - self._last_fail_t >= self.cfg.plan_retry_s
        if t_s - self._last_plan_t >= self.cfg.replan_period_s:
            return True
        if self._maps.version != self._planned_map_version:
            # Check a new map against the plan once, not at every control tick until the
            # min_replan_interval_s replan: the costmap build is the navigator's main cost.
            if self._maps.version != self._checked_map_version:
                self._checked_map_version = self._maps.version
                cm = self._build_costmap(x, y)
                if path_blocked(cm, self._plan.path_xy, self._follower.path_index,
                                max(self.cfg.footprint_clear_radius_m,
                                    self.cfg.costmap.robot_radius_m), (x, y)):
                    return True
            return t_s - self._last_plan_t >= self.cfg.min_replan_interval_s
        return False

    def _replan(self, x: float, y: float, t_s: float) -> bool:
        cm = self._build_costmap(x, y)
        self._planned_map_version = self._maps.version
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

    def _start_recovery(self, x: float, y: float, yaw: float, t_s: float) -> tuple[float, float]:
        self._stats["recoveries"] += 1
        if not self._stuck.start(self.cfg, self._maps, x, y, yaw, t_s):
            self._advance("goal_skipped", "stuck", t_s, x, y)
            return 0.0, 0.0
        self._state = NavState.RECOVERING
        self._plan = None
        self._follower.set_path(np.zeros((0, 2)))
        self._follower.reset_speed()
        return self._recovery_cmd(x, y, yaw, t_s)

    def _recovery_cmd(self, x: float, y: float, yaw: float, t_s: float) -> tuple[float, float]:
        cmd = self._stuck.cmd(self.cfg, self._waypoints[self._goal_index], x, y, yaw, t_s)
        if cmd is not None:
            return cmd
        self._state = NavState.ACTIVE
        self._last_fail_t = -math.inf
        return 0.0, 0.0  # replans on the next tick
