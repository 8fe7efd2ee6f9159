"""The navigator's configuration, states and events (plain dataclasses, no logic beyond validation)."""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

from ctramp_navigation.costmap import CostmapConfig
from ctramp_navigation.planner import PlannerConfig
from ctramp_navigation.pure_pursuit import PurePursuitConfig


class NavState(str, Enum):
    IDLE = "idle"              # no waypoints
    ACTIVE = "active"          # planning / following towards the current goal
    RECOVERING = "recovering"  # backing up / rotating after getting stuck
    FINISHED = "finished"      # every waypoint reached or skipped (never with loop=True)


@dataclass(frozen=True)
class NavigatorConfig:
    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    follower: PurePursuitConfig = field(default_factory=PurePursuitConfig)
    goal_tolerance_m: float = 0.5
    footprint_clear_radius_m: float = 0.35   # own-footprint obstacle cells ignored within this
    replan_period_s: float = 5.0
    min_replan_interval_s: float = 1.0       # map-change replans (path still free) at most this often
    plan_retry_s: float = 1.0                # wait after a failed plan before trying again
    max_plan_failures: int = 2               # consecutive "no path" answers before skipping a goal
    stuck_timeout_s: float = 6.0
    stuck_min_progress_m: float = 0.25
    backup_speed_mps: float = 0.3
    backup_duration_s: float = 1.5
    rotate_speed_rps: float = 1.0
    rotate_duration_s: float = 1.5
    stuck_mark_radius_m: float = 0.25        # virtual obstacle put where the robot was heading
    max_recoveries_per_goal: int = 3
    goal_timeout_s: float = 0.0              # 0 = no per-goal time limit
    loop: bool = False                       # restart at waypoint 0 after the last one
    control_period_s: float = 0.1            # assumed step for the first command (accel limit)

    def validate(self) -> None:
        self.costmap.validate()
        self.follower.validate()
        positive = ("goal_tolerance_m", "replan_period_s", "stuck_timeout_s",
                    "stuck_min_progress_m", "control_period_s")
        for name in positive:
            if not getattr(self, name) > 0.0:
                raise ValueError(f"NavigatorConfig.{name} must be > 0, got {getattr(self, name)}")
        non_negative = ("footprint_clear_radius_m", "min_replan_interval_s", "plan_retry_s",
                        "backup_speed_mps", "backup_duration_s", "rotate_speed_rps",
                        "rotate_duration_s", "stuck_mark_radius_m", "goal_timeout_s")
        for name in non_negative:
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"NavigatorConfig.{name} must be >= 0, got {getattr(self, name)}")
        if self.max_plan_failures < 1 or self.max_recoveries_per_goal < 0:
            raise ValueError("max_plan_failures must be >= 1 and max_recoveries_per_goal >= 0")


@dataclass(frozen=True)
class NavEvent:
    kind: str                      # "goal_reached" | "goal_skipped" | "finished"
    goal_index: int
    goal_xy: tuple[float, float]
    t_s: float
    reason: str = ""               # for skips: "no_path" | "stuck" | "timeout" | "outside_map" | "in_obstacle"
