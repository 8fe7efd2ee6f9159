"""Pure pursuit and the Navigator, driven by a unicycle model in the test (fast, no physics).

The SimWorld-based end-to-end test lives at the bottom and is skipped while ctramp_sim.world
is unavailable.
"""
import math

import numpy as np
import pytest

from ctramp_navigation.costmap import CostmapConfig
from ctramp_navigation.planner import resample_polyline
from ctramp_navigation.navigator import NavEvent, NavigatorConfig, NavState, Navigator
from ctramp_navigation.pure_pursuit import PurePursuit, PurePursuitConfig, wrap_angle

RES = 0.1
DT = 0.1


class Unicycle:
    """x += v cos(yaw) dt ...; a move into a `walls` cell (within radius_m) is refused."""

    def __init__(self, x, y, yaw, walls=None, radius_m=0.2):
        self.x, self.y, self.yaw = x, y, yaw
        self.walls = walls
        self.radius_m = radius_m
        self.t = 0.0
        self.max_dev = 0.0

    def blocked(self, x, y):
        if self.walls is None:
            return False
        for a in np.linspace(0, 2 * math.pi, 8, endpoint=False):
            i = int((x + self.radius_m * math.cos(a)) / RES)
            j = int((y + self.radius_m * math.sin(a)) / RES)
            if not (0 <= j < self.walls.shape[0] and 0 <= i < self.walls.shape[1]) \
                    or self.walls[j, i]:
                return True
        return False

    def step(self, v, w):
        nx = self.x + v * math.cos(self.yaw) * DT
        ny = self.y + v * math.sin(self.yaw) * DT
        if not self.blocked(nx, ny):
            self.x, self.y = nx, ny
        self.yaw = wrap_angle(self.yaw + w * DT)
        self.t += DT


def drive(nav, robot, t_max_s):
    events, cmds = [], []
    while robot.t < t_max_s and nav.state not in (NavState.FINISHED, NavState.IDLE):
        v, w = nav.compute_cmd(robot.x, robot.y, robot.yaw, robot.t)
        cmds.append((v, w))
        robot.step(v, w)
        events += nav.pop_events()
    return events, cmds


# ------------------------------------------------------------------ pure pursuit
def follow(path, x, y, yaw, steps=400, cfg=PurePursuitConfig()):
    pp = PurePursuit(cfg)
    pp.set_path(path)
    dense = resample_polyline(path, 0.01)
    robot = Unicycle(x, y, yaw)
    dev = []
    for _ in range(steps):
        v, w = pp.compute(robot.x, robot.y, robot.yaw, DT)
        assert abs(w) <= cfg.max_yaw_rate_rps + 1e-9 and v <= cfg.max_speed_mps + 1e-9
        robot.step(v, w)
        d = np.hypot(dense[:, 0] - robot.x, dense[:, 1] - robot.y).min()
        dev.append(d)
        if math.dist((robot.x, robot.y), path[-1]) < 0.2:
            break
    return robot, np.array(dev)


def test_pure_pursuit_converges_on_straight_path():
    path = np.stack([np.linspace(0, 10, 41), np.full(41, 2.0)], axis=1)
    robot, dev = follow(path, 0.0, 1.0, 0.0)  # starts 1 m off the line
    assert math.dist((robot.x, robot.y), path[-1]) < 0.2
    assert dev[len(dev) // 2:].max() < 0.05


def test_pure_pursuit_tracks_curve():
    a = np.linspace(0, math.pi, 60)
    path = np.stack([5 + 3 * np.cos(a), 3 * np.sin(a)], axis=1)  # half circle, r = 3 m
    robot, dev = follow(path, 8.0, 0.0, math.pi / 2)
    assert math.dist((robot.x, robot.y), path[-1]) < 0.2
    assert dev.max() < 0.2


def test_pure_pursuit_rotates_in_place_when_facing_away():
    pp = PurePursuit(PurePursuitConfig())
    pp.set_path(np.array([[0.0, 0.0], [5.0, 0.0]]))
    v, w = pp.compute(0.0, 0.0, math.pi, DT)
    assert v == 0.0 and abs(w) == pytest.approx(2.0)
    v, w = pp.compute(4.8, 0.0, 0.0, DT)  # near the goal: slow
    assert 0.0 < v <= 0.2


# ------------------------------------------------------------------ navigator
def box_world():
    """15 m x 15 m, a wall at x = 7.5 m from y = 0 to 11 m."""
    grid = np.zeros((150, 150), np.int8)
    grid[:110, 74:76] = 1
    return grid


def test_navigator_reaches_waypoints_around_wall():
    grid = box_world()
    nav = Navigator(NavigatorConfig())
    nav.update_map(grid, RES)
    wps = np.array([[12.0, 2.0], [12.0, 13.0], [2.0, 13.0]])
    nav.set_waypoints(wps)
    robot = Unicycle(2.0, 2.0, 0.0, walls=grid.astype(bool))
    events, cmds = drive(nav, robot, 120.0)
    kinds = [(e.kind, e.goal_index) for e in events]
    assert kinds == [("goal_reached", 0), ("goal_reached", 1), ("goal_reached", 2),
                     ("finished", 2)]
    assert nav.state is NavState.FINISHED and nav.compute_cmd(robot.x, robot.y, 0, 999) == (0, 0)
    assert max(v for v, _ in cmds) > 0.9  # cruises
    assert nav.stats["recoveries"] == 0


def test_navigator_is_deterministic():
    def run():
        nav = Navigator()
        nav.update_map(box_world(), RES)
        nav.set_waypoints([[12.0, 2.0]])
        robot = Unicycle(2.0, 2.0, 1.0)
        return drive(nav, robot, 40.0)[1]
    assert run() == run()


def test_navigator_optimistic_unknown_and_replans_on_map_change():
    unknown = -np.ones((150, 150), np.int8)
    nav = Navigator(NavigatorConfig(replan_period_s=100.0))
    nav.update_map(unknown, RES)
    nav.set_waypoints([[12.0, 2.0]])
    robot = Unicycle(2.0, 2.0, 0.0)
    nav.compute_cmd(robot.x, robot.y, robot.yaw, 0.0)
    straight = nav.path
    assert straight is not None and np.ptp(straight[:, 1]) < 1e-6  # through unknown space
    # the wall is discovered: the straight path is blocked, replan at once
    seen = unknown.copy()
    seen[:110, 74:76] = 1
    nav.update_map(seen, RES)
    v, w = nav.compute_cmd(robot.x, robot.y, robot.yaw, 0.1)
    assert nav.path[:, 1].max() > 11.0
    assert nav.stats["plans"] == 2


def test_navigator_skips_unreachable_goal():
    grid = np.zeros((150, 150), np.int8)
    grid[90:121, 90] = grid[90:121, 120] = grid[90, 90:121] = grid[120, 90:121] = 1
    nav = Navigator(NavigatorConfig(max_plan_failures=2, plan_retry_s=0.5))
    nav.update_map(grid, RES)
    nav.set_waypoints([[10.5, 10.5], [3.0, 12.0]])  # the first is inside a closed box
    robot = Unicycle(2.0, 2.0, 0.0, walls=grid.astype(bool))
    events, _ = drive(nav, robot, 60.0)
    assert events[0] == NavEvent("goal_skipped", 0, (10.5, 10.5), pytest.approx(0.5), "no_path")
    assert [(e.kind, e.goal_index) for e in events[1:]] == [("goal_reached", 1), ("finished", 1)]


def test_stuck_recovery_marks_hidden_obstacle_and_goes_around():
    mapped = np.zeros((150, 150), np.int8)
    hidden = np.zeros((150, 150), bool)
    hidden[60:90, 74:77] = True  # a 3 m wall the map does not show (e.g. below the LiDAR)
    nav = Navigator(NavigatorConfig(stuck_timeout_s=3.0, stuck_mark_radius_m=0.6))
    nav.update_map(mapped, RES)
    nav.set_waypoints([[12.0, 7.5]])
    robot = Unicycle(2.0, 7.5, 0.0, walls=hidden)
    states = []
    while robot.t < 90.0 and nav.state is not NavState.FINISHED:
        v, w = nav.compute_cmd(robot.x, robot.y, robot.yaw, robot.t)
        states.append(nav.state)
        robot.step(v, w)
    assert NavState.RECOVERING in states
    assert nav.stats["recoveries"] >= 1
    assert nav.stats["reached"] == 1 and nav.stats["skipped"] == 0


def test_stuck_too_often_skips_goal():
    mapped = np.zeros((150, 150), np.int8)
    hidden = np.zeros((150, 150), bool)
    hidden[:, 74:77] = True  # the hidden wall spans the whole world
    cfg = NavigatorConfig(stuck_timeout_s=2.0, max_recoveries_per_goal=2)
    nav = Navigator(cfg)
    nav.update_map(mapped, RES)
    nav.set_waypoints([[12.0, 7.5], [2.0, 12.0]])
    robot = Unicycle(2.0, 7.5, 0.0, walls=hidden)
    events, cmds = drive(nav, robot, 200.0)
    assert events[0].kind == "goal_skipped" and events[0].reason == "stuck"
    assert nav.stats["recoveries"] == 3  # two recoveries, the third stuck skips
    assert any(v < 0 for v, _ in cmds)  # it backed up
    assert events[-1].kind == "finished" and nav.stats["reached"] == 1


def test_footprint_marked_as_obstacle_does_not_trap_robot():
    grid = np.zeros((100, 100), np.int8)
    grid[48:53, 18:23] = 1  # the robot's own body seen as an obstacle around (2.05, 5.05)
    nav = Navigator()
    nav.update_map(grid, RES)
    nav.set_waypoints([[8.0, 5.0]])
    v, w = nav.compute_cmd(2.05, 5.05, 0.0, 0.0)
    assert nav.path is not None and v > 0.0


def test_goal_timeout_and_loop():
    nav = Navigator(NavigatorConfig(goal_timeout_s=5.0, loop=True))
    nav.update_map(np.zeros((100, 100), np.int8), RES)
    nav.set_waypoints([[8.0, 5.0], [2.0, 5.0]])
    robot = Unicycle(2.0, 5.0, 0.0)
    events, _ = drive(nav, robot, 40.0)
    reasons = [(e.kind, e.goal_index, e.reason) for e in events]
    assert ("goal_reached", 1, "") in reasons or ("goal_skipped", 1, "timeout") in reasons
    assert all(k != "finished" for k, _, _ in reasons)
    assert ("goal_skipped", 0, "timeout") in reasons  # 6 m at <= 1 m/s needs more than 5 s


def test_loop_with_every_waypoint_in_reach_does_not_spin_forever():
    nav = Navigator(NavigatorConfig(loop=True))
    nav.update_map(np.zeros((50, 50), np.int8), RES)
    nav.set_waypoints([[2.0, 2.0], [2.1, 2.0]])
    nav.compute_cmd(2.0, 2.0, 0.0, 0.0)
    assert [e.goal_index for e in nav.pop_events()] == [0, 1]
    assert nav.state is NavState.ACTIVE and nav.goal_index == 0


def test_no_map_waits_and_bad_config_raises():
    nav = Navigator()
    assert nav.state is NavState.IDLE and nav.compute_cmd(0, 0, 0, 0) == (0.0, 0.0)
    nav.set_waypoints([[1.0, 1.0]])
    assert nav.state is NavState.ACTIVE and nav.compute_cmd(0, 0, 0, 0) == (0.0, 0.0)
    with pytest.raises(ValueError, match="goal_tolerance_m"):
        Navigator(NavigatorConfig(goal_tolerance_m=0.0))
    with pytest.raises(ValueError, match="inflation_radius_m"):
        Navigator(NavigatorConfig(costmap=CostmapConfig(inflation_radius_m=0.1)))
    with pytest.raises(ValueError):
        nav.set_waypoints([[np.nan, 0.0]])


# ------------------------------------------------------------------ pybullet world
@pytest.mark.parametrize("map_mode", ["ground_truth", "discovered"])
def test_navigator_drives_jackal_in_sim_world_to_sampled_waypoints(map_mode):
    """Jackal in pybullet reaches 3 waypoints of the largest region.

    ground_truth: the navigator knows the untraversable cells. discovered: it starts with an
    all-unknown (optimistic) map and sees the truth within 4 m of the robot, updated at 2 Hz,
    so it has to replan as obstacles appear.
    """
    pytest.importorskip("pybullet")
    from ctramp_sim.terrain import TerrainConfig, generate_terrain
    from ctramp_navigation.traversability import (largest_traversable_region, sample_points,
                                           untraversable_mask)
    from ctramp_sim.world import SimWorld

    terrain = generate_terrain(TerrainConfig(size_m=15.0, cells=128), seed=11)
    res = terrain.resolution_m
    region = largest_traversable_region(terrain)
    pts = sample_points(region, 4, 4.0, np.random.default_rng(0), res)
    start, goals = pts[0], pts[1:]
    truth = untraversable_mask(terrain).astype(np.int8)
    known = np.full(truth.shape, -1, np.int8)
    cx = (np.arange(truth.shape[1]) + 0.5) * res
    cy = (np.arange(truth.shape[0]) + 0.5) * res
    nav = Navigator(NavigatorConfig())
    nav.update_map(truth if map_mode == "ground_truth" else known, res)
    nav.set_waypoints(goals)
    events = []
    with SimWorld(terrain, [(start[0], start[1], 0.0)]) as world:
        step = 0
        while world.sim_time_s < 150.0 and nav.state is not NavState.FINISHED:
            pose = world.robot_pose(0)
            x, y = pose.position[0], pose.position[1]
            if map_mode == "discovered" and step % 5 == 0:
                seen = (cx[None, :] - x) ** 2 + (cy[:, None] - y) ** 2 <= 4.0 ** 2
                known[seen] = truth[seen]
                nav.update_map(known, res)
            v, w = nav.compute_cmd(x, y, pose.yaw, world.sim_time_s)
            world.set_cmd_vel(0, v, w)
            world.step_for(0.1)
            step += 1
            events += nav.pop_events()
        end = world.robot_pose(0).position
    assert [(e.kind, e.goal_index) for e in events] == [
        ("goal_reached", 0), ("goal_reached", 1), ("goal_reached", 2), ("finished", 2)], \
        (events, nav.stats)
    assert math.dist(end[:2], goals[-1]) <= nav.cfg.goal_tolerance_m
    if map_mode == "discovered":
        assert nav.stats["plans"] > 3  # replanned as the map filled in


def test_unchanged_map_is_checked_against_the_plan_once(monkeypatch):
    """A map update that does not block the path costs one costmap build, not one per control
    tick until min_replan_interval_s has passed (docs/performance.md, change 3)."""
    cfg = NavigatorConfig(min_replan_interval_s=5.0, replan_period_s=100.0)
    nav = Navigator(cfg)
    grid = np.zeros((60, 60), np.int8)
    nav.update_map(grid, RES)
    nav.set_waypoints(np.array([[5.0, 3.0]]))
    robot = Unicycle(1.0, 3.0, 0.0)
    drive(nav, robot, 0.5)                       # planned
    builds = []
    original = nav._build_costmap
    monkeypatch.setattr(nav, "_build_costmap", lambda x, y: builds.append(1) or original(x, y))
    nav.update_map(grid, RES)                    # same free map, new version
    t_end = robot.t + 2.0
    while robot.t < t_end:                       # 20 control ticks, all before min_replan_interval_s
        v, w = nav.compute_cmd(robot.x, robot.y, robot.yaw, robot.t)
        robot.step(v, w)
    assert len(builds) == 1
