import numpy as np
import pytest
from ctramp_floorplan.configs import tiny_config
from ctramp_floorplan.exploration import ExplorationConfig, NoFreeSpaceError, explore
from ctramp_floorplan.frontier import bfs_until, descend, frontier_clusters, traversable
from ctramp_floorplan.generate import process_plan
from ctramp_floorplan.generator import GeneratorConfig, generate_floor_plan
from ctramp_floorplan.grid import FREE, KNOWN_FREE, KNOWN_OBSTACLE, OBSTACLE, UNKNOWN, VOID, FloorPlan
from ctramp_floorplan.lidar2d import Lidar2D, LidarConfig


def two_rooms() -> FloorPlan:
    """Two 3 m x 3 m rooms (0.1 m cells) joined by a 1 m door, void outside."""
    g = np.full((40, 72), VOID, np.uint8)
    g[2:38, 2:70] = OBSTACLE
    g[4:34, 4:34] = FREE
    g[4:34, 36:66] = FREE
    g[14:24, 34:36] = FREE  # the door
    return FloorPlan(g, 0.1, np.zeros(g.shape, np.int32), [], name="two_rooms")


def test_lidar_sees_walls_but_not_through_them():
    plan = two_rooms()
    known = np.zeros(plan.shape, np.uint8)
    Lidar2D(LidarConfig(beams=720, range_m=8.0), 0.1).observe(plan.grid, known, (5, 10))
    assert (known[4:34, 4:34] == KNOWN_FREE).mean() > 0.98       # the whole room seen
    assert (known[3, 5:18] == KNOWN_OBSTACLE).all()               # its wall, as obstacle
    assert (known[3, 5:33] == KNOWN_OBSTACLE).mean() > 0.8        # (grazing beams leave gaps)
    assert (known[plan.grid == VOID] == UNKNOWN).all()            # never the outside
    assert not (known[plan.grid == OBSTACLE] == KNOWN_FREE).any()
    assert (known[4:12, 40:66] == UNKNOWN).mean() > 0.9           # second room, out of the door's sight


def test_frontier_at_the_door_and_bfs_path():
    plan = two_rooms()
    known = np.zeros(plan.shape, np.uint8)
    Lidar2D(LidarConfig(range_m=2.0), 0.1).observe(plan.grid, known, (18, 12))
    clusters = frontier_clusters(known, min_cells=3)
    assert clusters and all(known[tuple(c.center)] == KNOWN_FREE for c in clusters)
    trav = traversable(known, 2.0)
    goals = np.zeros(plan.shape, bool)
    goals[tuple(clusters[0].center)] = True
    trav |= goals
    dist, goal = bfs_until(trav, (18, 12), goals)
    assert goal == tuple(clusters[0].center)
    path = descend(dist, goal)
    assert path[0] == (18, 12) and path[-1] == goal and len(path) == dist[goal] + 1
    assert all(max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1 for a, b in zip(path[:-1], path[1:]))


def test_exploration_covers_a_small_plan():
    plan = two_rooms()
    rec = explore(plan, ExplorationConfig(lidar=LidarConfig(range_m=3.0), max_steps=30), np.random.default_rng(0))
    assert rec.coverage[-1] > 0.95 and rec.candidates and len(rec.snapshots) >= 1
    free_known = rec.final_known == KNOWN_FREE
    assert not (free_known & (plan.grid != FREE)).any()


def test_generated_plan_exploration_is_deterministic():
    plan = generate_floor_plan(1, GeneratorConfig(width_m=[16.0, 18.0], depth_m=[10.0, 12.0], resolution_m=0.2))
    cfg = ExplorationConfig(lidar=LidarConfig(beams=180, range_m=5.0), max_steps=10)
    a = explore(plan, cfg, np.random.default_rng(7))
    b = explore(plan, cfg, np.random.default_rng(7))
    assert a.candidates == b.candidates and np.array_equal(a.final_known, b.final_known)
    assert a.coverage[-1] > a.coverage[0]


def test_plan_without_free_space_is_skipped():
    g = np.full((30, 30), OBSTACLE, np.uint8)
    plan = FloorPlan(g, 0.1, np.zeros(g.shape, np.int32), [], name="solid")
    with pytest.raises(NoFreeSpaceError, match="solid: the plan has no free space"):
        explore(plan, ExplorationConfig(), np.random.default_rng(0))
    assert process_plan(plan, tiny_config(), 0) == {"skip": "solid: the plan has no free space"}


def test_generation_warns_about_and_records_a_plan_without_free_space(tmp_path):
    from ctramp_floorplan.generate import make_split
    from ctramp_floorplan.stats import plan_statistics
    cfg = tiny_config()
    g = np.full((30, 30), OBSTACLE, np.uint8)
    plan = FloorPlan(g, 0.2, np.zeros(g.shape, np.int32), [], name="solid")
    jobs = iter([(7, plan_statistics(plan), process_plan(plan, cfg, 7))])
    with pytest.warns(UserWarning, match="test plan 7: solid: the plan has no free space; skipped"):
        entry, per_plan = make_split(cfg, "test", tmp_path, jobs, 1, stats_only=False)
    assert entry["skipped"] == [{"plan": 7, "reason": "solid: the plan has no free space"}]
    assert entry["crops"] == 0 and per_plan == []
