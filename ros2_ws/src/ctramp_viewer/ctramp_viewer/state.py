"""What the page shows, aggregated from the stack's topics (thread-safe; no rclpy).

The ROS node calls the ``set_*`` methods from its executor thread; the web server reads
``snapshot()`` and ``layer_image()`` from its event loop. Arrays are replaced, never mutated,
so a reader holding a reference is safe outside the lock. Every change bumps the version of
the layers it affects and calls ``on_change`` (set by the server) with the robot id.

Every layer is drawn on the grid of the robot's elevation map (the page places the map and the
paths by it): a prediction or obstacle layer made when a rolling map stood elsewhere is moved
onto it by whole cells (ctramp_common.grid_shift), so it shows at its place in the map frame.

Figures (as ctramp_stack.status): coverage = known cells / all cells of the robot's own map;
information gain I = (cells known to the prediction - cells observed) / all cells (thesis
eq. 3.2), at the prediction's stamp.
"""
from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ctramp_common.grid_shift import cell_offset, shifted
from ctramp_viewer import render
from ctramp_viewer.node_health import NodeLevels
from ctramp_viewer.relay_links import LinkInfo

LAYERS = ("working", "observed", "predicted", "obstacles")
LAYER_LABELS = {"working": "working map (observed + predicted)", "observed": "map (observed)",
                "predicted": "predicted map", "obstacles": "obstacle layer"}
STAMP_RESET_S = 5.0
_LAYER_INPUTS = {"elevation": ("working", "observed"), "prediction": ("working", "predicted"),
                 "obstacles": ("obstacles",)}


class Series:
    """A time series that keeps at most ``max_points`` by thinning old samples 2:1."""

    def __init__(self, max_points: int = 400) -> None:
        self.max_points = max_points
        self.points: list[tuple[float, float]] = []

    def append(self, t: float, v: float) -> None:
        if self.points and t < self.points[-1][0]:
            self.points.clear()  # time went back: a bag replayed again or a new sim run
        self.points.append((round(float(t), 3), round(float(v), 5)))
        if len(self.points) > self.max_points:
            head, tail = self.points[:-self.max_points // 4], self.points[-self.max_points // 4:]
            self.points = head[::2] + tail


@dataclass
class Grid:
    """Where a robot's grid lies in the map frame."""

    resolution_m: float
    origin_xy_m: tuple[float, float]
    width: int
    height: int

    def to_json(self) -> dict:
        return {"resolution_m": self.resolution_m, "origin": list(self.origin_xy_m),
                "width": self.width, "height": self.height}

    @classmethod
    def of(cls, layer: np.ndarray, resolution_m: float | None, origin_xy_m: tuple[float, float] | None
           ) -> "Grid | None":
        if resolution_m is None or origin_xy_m is None:
            return None
        return cls(float(resolution_m), (float(origin_xy_m[0]), float(origin_xy_m[1])),
                   int(layer.shape[1]), int(layer.shape[0]))


def on_grid(layer: np.ndarray | None, layer_grid: Grid | None, grid: Grid | None, fill: float) -> np.ndarray | None:
    """A layer as drawn on the robot's map grid: moved by whole cells when the two grids differ
    only by a rolling map's move; otherwise (unknown or other grids) as it is."""
    if layer is None or layer_grid is None or grid is None or layer_grid == grid:
        return layer
    if (layer_grid.resolution_m, layer_grid.width, layer_grid.height) != (grid.resolution_m, grid.width, grid.height):
        return layer
    d = cell_offset(layer_grid.origin_xy_m, grid.origin_xy_m, grid.resolution_m)
    return layer if d is None else shifted(layer, d[0], d[1], fill)


@dataclass
class RobotState:
    elevation: np.ndarray | None = None
    prediction: np.ndarray | None = None
    prediction_confidence: np.ndarray | None = None
    prediction_stamp_s: float | None = None
    obstacles: np.ndarray | None = None
    obstacles_source: str = ""
    grid: Grid | None = None               # the elevation map's: every layer is drawn on it
    prediction_grid: Grid | None = None
    obstacles_grid: Grid | None = None
    map_stamp_s: float | None = None
    known_cells: int = 0
    coverage: float | None = None
    info_gain: float | None = None
    predictions: int = 0
    trajectory: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.float32))
    plan: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.float32))
    goal_xy: list[float] | None = None
    goal_state: str | None = None
    versions: dict[str, int] = field(default_factory=lambda: {name: 0 for name in LAYERS})
    coverage_series: Series = field(default_factory=Series)
    info_gain_series: Series = field(default_factory=Series)


def decimate(xy: np.ndarray, max_points: int) -> np.ndarray:
    """At most max_points of a polyline, evenly strided, the last point always kept."""
    if len(xy) <= max_points:
        return xy
    idx = np.unique(np.append(np.linspace(0, len(xy) - 1, max_points - 1).astype(np.int64), len(xy) - 1))
    return xy[idx]


class ViewerState:
    def __init__(self, default_size_m: float = 30.0, max_path_points: int = 1000) -> None:
        self.lock = threading.Lock()
        self.robots: dict[str, RobotState] = {}
        self.links: list[LinkInfo] = []
        self.health = NodeLevels()   # each node's /diagnostics level (its own lock)
        self.sim_time_s: float | None = None
        self.clock_samples: list[tuple[float, float]] = []  # (wall monotonic, sim)
        self.rtf_series = Series()
        self.default_size_m = default_size_m
        self.max_path_points = max_path_points
        self.on_change: Callable[[str | None], None] | None = None
        self.revision = 0  # bumped on every change the page shows
        self._image_cache: dict[tuple[str, str], tuple[int, bytes | None]] = {}

    # ------------------------------------------------------------------ updates
    def add_robot(self, robot: str) -> bool:
        with self.lock:
            if robot in self.robots:
                return False
            self.robots[robot] = RobotState()
        self._changed(robot)
        return True

    def _robot(self, robot: str) -> RobotState:
        if robot not in self.robots:
            self.robots[robot] = RobotState()
        return self.robots[robot]

    def _bump(self, r: RobotState, source: str) -> None:
        for layer in _LAYER_INPUTS[source]:
            r.versions[layer] += 1

    def _changed(self, robot: str | None) -> None:
        with self.lock:
            self.revision += 1
        if self.on_change is not None:
            self.on_change(robot)

    def set_elevation(self, robot: str, elevation: np.ndarray, resolution_m: float,
                      origin_xy_m: tuple[float, float], stamp_s: float) -> None:
        known = int(np.count_nonzero(np.isfinite(elevation)))
        with self.lock:
            r = self._robot(robot)
            r.elevation, r.map_stamp_s, r.known_cells = elevation, stamp_s, known
            grid = Grid.of(elevation, resolution_m, origin_xy_m)
            if r.grid is not None and grid != r.grid:   # a rolling map moved: redraw the others on it
                self._bump(r, "prediction")
                self._bump(r, "obstacles")
            r.grid = grid
            r.coverage = known / max(elevation.size, 1)
            r.coverage_series.append(stamp_s, r.coverage)
            self._bump(r, "elevation")
        self._changed(robot)

    def set_prediction(self, robot: str, height: np.ndarray, confidence: np.ndarray | None,
                       stamp_s: float, resolution_m: float | None = None,
                       origin_xy_m: tuple[float, float] | None = None) -> None:
        n_pred = int(np.count_nonzero(np.isfinite(height)))
        with self.lock:
            r = self._robot(robot)
            r.prediction, r.prediction_confidence, r.prediction_stamp_s = height, confidence, stamp_s
            r.prediction_grid = Grid.of(height, resolution_m, origin_xy_m)
            r.predictions += 1
            r.info_gain = (n_pred - r.known_cells) / max(height.size, 1)
            r.info_gain_series.append(stamp_s, r.info_gain)
            self._bump(r, "prediction")
        self._changed(robot)

    def set_obstacles(self, robot: str, grid: np.ndarray, source: str, resolution_m: float | None = None,
                      origin_xy_m: tuple[float, float] | None = None) -> None:
        with self.lock:
            r = self._robot(robot)
            r.obstacles, r.obstacles_source = grid, source
            r.obstacles_grid = Grid.of(grid, resolution_m, origin_xy_m)
            self._bump(r, "obstacles")
        self._changed(robot)

    def set_trajectory(self, robot: str, xy: np.ndarray) -> None:
        with self.lock:
            self._robot(robot).trajectory = decimate(np.asarray(xy, np.float32), self.max_path_points)
        self._changed(robot)

    def set_plan(self, robot: str, xy: np.ndarray) -> None:
        with self.lock:
            self._robot(robot).plan = decimate(np.asarray(xy, np.float32), self.max_path_points)
        self._changed(robot)

    def set_goal_status(self, robot: str, text: str) -> bool:
        """Navigator goal_status JSON; False (nothing changed) when it is not such a JSON."""
        try:
            body = json.loads(text)
            goal = body.get("goal_xy")
            goal = [float(goal[0]), float(goal[1])] if goal is not None else None
            state = str(body.get("state", ""))
        except (ValueError, TypeError, AttributeError, IndexError):
            return False
        with self.lock:
            r = self._robot(robot)
            r.goal_xy, r.goal_state = goal, state
        self._changed(robot)
        return True

    def set_clock(self, sim_s: float, wall_s: float | None = None, from_stamps: bool = False) -> None:
        """A /clock reading, or (from_stamps) a message stamp: then only a newer one moves the
        clock, and one more than STAMP_RESET_S older restarts it (a new run, a bag replayed)."""
        wall_s = time.monotonic() if wall_s is None else wall_s
        with self.lock:
            if self.sim_time_s is not None and sim_s < self.sim_time_s:
                if from_stamps and sim_s > self.sim_time_s - STAMP_RESET_S:
                    return  # another robot's slightly older stamp
                self.clock_samples.clear()
            self.sim_time_s = sim_s
            if not self.clock_samples or wall_s - self.clock_samples[-1][0] >= 0.25:
                self.clock_samples = (self.clock_samples + [(wall_s, sim_s)])[-40:]
                rtf = self._rtf()
                if rtf is not None:
                    self.rtf_series.append(sim_s, rtf)
        # no on_change: the clock alone does not warrant a page update

    def set_health(self, name: str, hardware_id: str, level: int, message: str) -> None:
        """One /diagnostics status; the page is told only when a node appears or its level changes."""
        if self.health.update(name, hardware_id, level, message):
            self._changed(None)

    def set_links(self, links: list[LinkInfo]) -> None:
        with self.lock:
            self.links = list(links)
        self._changed(None)

    # ------------------------------------------------------------------ reading
    def _rtf(self) -> float | None:
        if len(self.clock_samples) < 2:
            return None
        (w0, s0), (w1, s1) = self.clock_samples[0], self.clock_samples[-1]
        return (s1 - s0) / (w1 - w0) if w1 - w0 > 2.0 else None

    def layer_version(self, robot: str, layer: str) -> int:
        with self.lock:
            r = self.robots.get(robot)
            return r.versions[layer] if r is not None else 0

    def layer_image(self, robot: str, layer: str) -> tuple[int, bytes | None, float | None]:
        """(version, PNG or None when the layer has no data yet, stamp [s] of its newest input),
        rendered once per version."""
        with self.lock:
            r = self.robots.get(robot)
            if r is None:
                return 0, None, None
            version = r.versions[layer]
            stamps = {"observed": [r.map_stamp_s], "predicted": [r.prediction_stamp_s],
                      "working": [r.map_stamp_s, r.prediction_stamp_s]}.get(layer, [])
            stamp = max((t for t in stamps if t is not None), default=None)  # the newest input shown
            cached = self._image_cache.get((robot, layer))
            if cached is not None and cached[0] == version:
                return cached[0], cached[1], stamp
            elevation, grid = r.elevation, r.grid
            pred = on_grid(r.prediction, r.prediction_grid, grid, np.nan)
            conf = on_grid(r.prediction_confidence, r.prediction_grid, grid, 0.0)
            obstacles = on_grid(r.obstacles, r.obstacles_grid, grid, -1)
        png = None
        if layer == "obstacles":
            png = render.encode_png(render.obstacle_rgba(obstacles)) if obstacles is not None else None
        elif layer == "observed":
            png = render.height_png(elevation) if elevation is not None else None
        elif layer == "predicted":
            png = render.height_png(pred, conf) if pred is not None else None
        else:
            wm = render.working_map(elevation, pred, conf)
            png = render.height_png(wm.height, wm.confidence) if wm is not None else None
        with self.lock:
            self._image_cache[(robot, layer)] = (version, png)
        return version, png, stamp

    def snapshot(self) -> dict:
        """Everything but the images, JSON-ready."""
        with self.lock:
            robots = {}
            for rid, r in sorted(self.robots.items()):
                grid = r.grid or Grid(self.default_size_m / 256, (0.0, 0.0), 256, 256)
                robots[rid] = {
                    "has_map": r.elevation is not None, "coverage": r.coverage, "info_gain": r.info_gain,
                    "predictions": r.predictions, "map_stamp_s": r.map_stamp_s, "grid": grid.to_json(),
                    "pose": r.trajectory[-1].tolist() if len(r.trajectory) else None,
                    "trajectory": np.round(r.trajectory.astype(np.float64), 2).tolist(),
                    "plan": np.round(r.plan.astype(np.float64), 2).tolist(),
                    "goal": r.goal_xy, "goal_state": r.goal_state, "obstacles_source": r.obstacles_source,
                    "versions": dict(r.versions),
                }
            return {
                "type": "state", "sim_time_s": self.sim_time_s, "rtf": self._rtf(), "robots": robots,
                "links": [l.to_json() for l in self.links], "health": self.health.to_json(),
                "series": {"coverage": {rid: list(r.coverage_series.points) for rid, r in self.robots.items()},
                           "info_gain": {rid: list(r.info_gain_series.points) for rid, r in self.robots.items()},
                           "rtf": list(self.rtf_series.points)},
            }
