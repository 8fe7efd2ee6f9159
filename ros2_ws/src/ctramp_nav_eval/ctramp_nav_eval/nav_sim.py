"""The closed loop of one robot, in-process (no DDS), the way dataset generation runs it.

SimRobot = Navigator + ElevationMap (LiDAR fused) + TrajectoryRecorder + the metrics a run
reports (distance driven, collisions). The world, LiDAR, mapping, navigator and the own-map
obstacle rule are the live stack's code (ctramp_datasets.episode shows the same loop).

Collision: the robot centre comes within ``collision_clearance_m`` of a true obstacle cell's
edge (the Jackal's half width is about 0.22 m, so the bumper touches the obstacle); each entry
counts once. pybullet keeps the robot out of the obstacle, so this is the contact a real
robot would have made.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ctramp_datasets.episode import _border_mask, _own_obstacle_grid
from ctramp_mapping.elevation_map import ElevationMap, ElevationMapConfig
from ctramp_mapping.trajectory_recorder import TrajectoryRecorder
from ctramp_navigation.costmap import CostmapConfig
from ctramp_navigation.distance import euclidean_distance_cells
from ctramp_navigation.navigator import Navigator, NavigatorConfig
from ctramp_navigation.prediction_costmap import PredictionCostConfig
from ctramp_navigation.pure_pursuit import PurePursuitConfig
from ctramp_nav_eval.environments import environment
from ctramp_sim.lidar import LidarConfig
from ctramp_sim.terrain import Terrain, TerrainConfig
from ctramp_sim.jackal import JackalSpec
from ctramp_sim.world_draw import WorldDraw


@dataclass(frozen=True)
class SimSettings:
    obstacle_density: float = 0.12       # TerrainConfig default; the "dense" setting raises it
    lidar_rate_hz: float = 1.0           # datagen 2 Hz, live stack 10 Hz; 1 Hz = 1 m of driving per scan
    lidar_horizontal_steps: int = 180    # 2 deg azimuth (live: 1 deg): half the ray casts on a shared CPU
    control_period_s: float = 0.1
    map_update_period_s: float = 1.0     # own map -> navigator, as the live mapping node (~1-2 Hz)
    prediction_period_s: float = 1.0     # prediction refresh (the live node predicts on map change)
    border_wall_m: float = 0.25
    collision_clearance_m: float = 0.22
    trajectory_min_distance_m: float = 0.1
    unknown_cost: float = 0.0            # the navigator's CostmapConfig.unknown_cost (0 = optimistic)
    prediction_cost: PredictionCostConfig = PredictionCostConfig()   # confidence -> cost (prediction_costmap)
    terrain_file: str = ""               # run on this terrain file, not the seed's world (environments)
    world_draw: WorldDraw | None = None  # the seed's drawn world and sensor (--world-config; environments)

    def terrain_config(self) -> TerrainConfig:
        return TerrainConfig(obstacle_density=self.obstacle_density)

    def jackal_spec(self) -> JackalSpec:
        """The Jackal with its LiDAR at the drawn mounting height (today's 0.29 m unless drawn)."""
        if self.world_draw is not None and "lidar" in self.world_draw.randomized:
            return self.world_draw.jackal_spec()
        return JackalSpec()

    def lidar(self, seed: int) -> LidarConfig:
        options = dict(rate_hz=self.lidar_rate_hz, horizontal_steps=self.lidar_horizontal_steps,
                       num_threads=1, seed=int(seed) % (2 ** 31))
        if self.world_draw is not None and "lidar" in self.world_draw.randomized:
            return self.world_draw.lidar_config(**options)
        return LidarConfig(**options)

    @property
    def cruise_speed_mps(self) -> float:
        if self.world_draw is not None and "speed" in self.world_draw.randomized:
            return self.world_draw.speed_mps
        return PurePursuitConfig.cruise_speed_mps


def make_environment(seed: int, settings: SimSettings) -> tuple[Terrain, np.ndarray]:
    """Terrain of this seed and settings (density, terrain file or world draw: environments) and its
    largest traversable region (datagen's rule)."""
    return environment(seed, settings.terrain_config(), settings.terrain_file, settings.world_draw)[:2]


def clearance_to_obstacles_m(obstacle: np.ndarray, resolution_m: float) -> np.ndarray:
    """float32[j, i]: distance from each cell centre to the nearest obstacle cell's edge."""
    if not obstacle.any():
        return np.full(obstacle.shape, np.inf, np.float32)
    src = np.where(obstacle, 0, 255).astype(np.uint8)
    return (euclidean_distance_cells(src) * resolution_m
            - 0.5 * resolution_m).astype(np.float32)


class SimRobot:
    def __init__(self, k: int, terrain: Terrain, settings: SimSettings, lidar: LidarConfig,
                 gt_clearance_m: np.ndarray, nav_cfg: NavigatorConfig | None = None,
                 emap: ElevationMap | None = None) -> None:
        self.k, self.id, self.settings = k, f"robot{k + 1}", settings
        self.res = terrain.resolution_m
        self.nav = Navigator(nav_cfg or NavigatorConfig(
            costmap=CostmapConfig(unknown_cost=settings.unknown_cost), control_period_s=settings.control_period_s,
            follower=PurePursuitConfig(cruise_speed_mps=settings.cruise_speed_mps)), settings.prediction_cost)
        self.emap = emap or ElevationMap(ElevationMapConfig(size_m=terrain.size_m, cells=terrain.shape[0],
                                                            max_range_m=lidar.max_range_m + 1.0))
        self.traj = TrajectoryRecorder(settings.trajectory_min_distance_m)
        self.border = _border_mask(terrain.shape, self.res, settings.border_wall_m)
        self.gt_clearance_m = gt_clearance_m
        self.distance_m = 0.0
        self.collisions = 0
        self._in_collision = False
        self.last_xy: tuple[float, float] | None = None

    def observe_pose(self, t_s: float, position) -> None:
        """Record the robot's (true) position at t_s: trajectory, distance and collision check."""
        x, y, z = (float(v) for v in position[:3])
        self.traj.add(t_s, x, y, z)
        if self.last_xy is not None:
            self.distance_m += math.hypot(x - self.last_xy[0], y - self.last_xy[1])
        self.last_xy = (x, y)
        i, j = int(x / self.res), int(y / self.res)
        ny, nx = self.gt_clearance_m.shape
        touching = not (0 <= i < nx and 0 <= j < ny) or \
            self.gt_clearance_m[j, i] < self.settings.collision_clearance_m
        if touching and not self._in_collision:
            self.collisions += 1
        self._in_collision = touching

    def fuse(self, scan) -> None:
        self.emap.fuse(scan.points_sensor, scan.sensor_rotation, scan.sensor_position, scan.stamp_s)

    def push_map(self) -> None:
        self.nav.update_map(_own_obstacle_grid(self.emap.elevation, self.res, self.border), self.res)

    @property
    def trajectory_xy(self) -> np.ndarray:
        return self.traj.xyz[:, :2].copy()
