"""Frontier exploration driving a Navigator: one goal at a time, re-chosen as the map grows.

Each tick (``update``) the explorer checks its Navigator: when it has no goal, finished or
skipped one, or the current goal stopped being worth it (its expected information fell below
the minimum because the robot or the prediction has covered it), it chooses the next frontier
(ctramp_navigation.frontiers). Goals given up on (skipped: no path, stuck, timeout) are
excluded for the rest of the run. With no reachable frontier left it reports ``done`` with
reason ``no_reachable_frontier`` and stops the robot, instead of spinning.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ctramp_common.grid_shift import cell_offset
from ctramp_navigation.frontiers import (Frontier, FrontierConfig, closed_layers, choose_frontier,
                                         expected_information, information_weight)
from ctramp_navigation.navigator import Navigator, NavState


@dataclass(frozen=True)
class ExplorerConfig:
    frontiers: FrontierConfig = field(default_factory=FrontierConfig)
    recheck_period_s: float = 2.0      # how often the current goal's worth is re-evaluated
    retry_period_s: float = 3.0        # wait before looking again when no frontier was reachable
    max_empty_choices: int = 3         # consecutive "no reachable frontier" answers before done

    def validate(self) -> None:
        self.frontiers.validate()
        if not self.recheck_period_s > 0.0 or not self.retry_period_s > 0.0 or self.max_empty_choices < 1:
            raise ValueError("recheck_period_s and retry_period_s must be > 0, max_empty_choices >= 1")


class Explorer:
    def __init__(self, nav: Navigator, cfg: ExplorerConfig = ExplorerConfig()) -> None:
        cfg.validate()
        self.nav, self.cfg = nav, cfg
        self.goal: Frontier | None = None
        self.excluded: list[tuple[float, float]] = []
        self.reached = 0
        self.given_up = 0
        self.done = False
        self.reason = ""
        self._events: list = []
        self._empty = 0
        self._last_check_t = -math.inf
        self._last_empty_t = -math.inf
        self._goal_origin = (0.0, 0.0)   # map origin when the goal was chosen (its goal_ij's grid)

    def update(self, x: float, y: float, t_s: float) -> Frontier | None:
        """Choose a new frontier when needed; returns the goal chosen now (None if unchanged)."""
        if self.done:
            return None
        for ev in self.nav.pop_events():
            self._events.append(ev)
            if ev.kind == "goal_reached":
                self.reached += 1
                self.excluded.append(ev.goal_xy)  # its surroundings are seen now
            elif ev.kind == "goal_skipped":
                self.given_up += 1
                self.excluded.append(ev.goal_xy)
        layers = self.nav.planning_layers()
        if layers is None:
            return None
        needs = self.nav.state in (NavState.IDLE, NavState.FINISHED) or self.goal is None
        if not needs and t_s - self._last_check_t >= self.cfg.recheck_period_s:
            self._last_check_t = t_s
            needs = self._goal_exhausted(layers)
        if not needs or t_s - self._last_empty_t < self.cfg.retry_period_s:
            return None
        costmap = self.nav.current_costmap(x, y)
        choice = choose_frontier(layers, costmap, (x, y), self.cfg.frontiers, self.excluded,
                                 planner=self.nav.cfg.planner)
        if choice is None:
            self._empty += 1
            self._last_empty_t = t_s
            self.goal = None
            self.nav.set_waypoints(np.zeros((0, 2)))
            if self._empty >= self.cfg.max_empty_choices:
                self.done, self.reason = True, "no_reachable_frontier"
            return None
        self._empty = 0
        self.goal, self._goal_origin = choice, self.nav.map_geometry[1]
        self.nav.set_waypoints(np.asarray([choice.goal_xy]))
        return choice

    def pop_events(self) -> list:
        """The Navigator's events this explorer consumed since the last call, oldest first."""
        ev, self._events = self._events, []
        return ev

    def stop(self, reason: str) -> None:
        """End the exploration (coverage goal, time limit): the robot stops."""
        self.done, self.reason = True, reason
        self.goal = None
        self.nav.set_waypoints(np.zeros((0, 2)))

    def _goal_exhausted(self, layers) -> bool:
        res, origin = self.nav.map_geometry
        moved = cell_offset(self._goal_origin, origin, res)   # a rolling map moved since the choice
        if moved is None:
            return False
        i, j = self.goal.goal_ij[0] - moved[0], self.goal.goal_ij[1] - moved[1]
        if not (0 <= i < layers.observed.shape[1] and 0 <= j < layers.observed.shape[0]):
            return False   # off the map now: the navigator skips it as outside_map
        r = max(1, int(round(self.cfg.frontiers.sensor_range_m / res)))
        w = information_weight(closed_layers(layers, res, self.cfg.frontiers.gap_closing_m))
        ny, nx = w.shape
        win = w[max(0, j - r):min(ny, j + r + 1), max(0, i - r):min(nx, i + r + 1)]
        # a box sum bounds the disc sum from above: cheap, and exhausted means really exhausted
        if float(win.sum()) >= self.cfg.frontiers.min_information:
            info = expected_information(win, res, self.cfg.frontiers.sensor_range_m)
            cj, ci = min(j, r), min(i, r)
            if float(info[cj, ci]) >= self.cfg.frontiers.min_information:
                return False
        self.excluded.append(self.goal.goal_xy)
        return True
