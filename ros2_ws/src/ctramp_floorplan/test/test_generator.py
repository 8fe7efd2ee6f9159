import cv2
import numpy as np
from ctramp_floorplan.generator import GeneratorConfig, generate_floor_plan
from ctramp_floorplan.grid import FREE, OBSTACLE, VOID
from ctramp_floorplan.stats import KTH_REFERENCE, aggregate_statistics, plan_statistics, statistics_table

SMALL = GeneratorConfig(width_m=[20.0, 24.0], depth_m=[12.0, 16.0], resolution_m=0.2)


def test_same_seed_same_plan_and_different_seeds_differ():
    a, b, c = generate_floor_plan(3, SMALL), generate_floor_plan(3, SMALL), generate_floor_plan(4, SMALL)
    np.testing.assert_array_equal(a.grid, b.grid)
    assert a.grid.shape != c.grid.shape or not np.array_equal(a.grid, c.grid)


def test_plan_is_an_enclosed_connected_office():
    for seed in range(3):
        plan = generate_floor_plan(seed, SMALL)
        g = plan.grid
        assert set(np.unique(g)) == {FREE, OBSTACLE, VOID}
        assert (g[0, :] == VOID).all() and (g[:, -1] == VOID).all()  # void margin
        # the building is closed: no free cell touches the void
        free = (g == FREE).astype(np.uint8)
        void_near = cv2.dilate((g == VOID).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        assert not (free.astype(bool) & void_near).any()
        # doors connect (almost) everything: one free region holds >= 97% of the free cells
        _, _, stats, _ = cv2.connectedComponentsWithStats(free, connectivity=4)
        assert stats[1:, cv2.CC_STAT_AREA].max() >= 0.97 * free.sum()
        assert "corridor" in plan.space_kinds and plan.space_kinds.count("room") >= 4


def test_clutter_toggle_only_adds_obstacles():
    with_c = generate_floor_plan(5, SMALL)
    without = generate_floor_plan(5, GeneratorConfig(**{**SMALL.to_dict(), "clutter": False}))
    assert with_c.grid.shape == without.grid.shape
    assert (with_c.grid == OBSTACLE).sum() >= (without.grid == OBSTACLE).sum()


def test_statistics_are_stated_beside_kth():
    plans = [generate_floor_plan(s, SMALL) for s in range(3)]
    per = [plan_statistics(p) for p in plans]
    for p in per:
        assert 0.6 < p["free_fraction"] < 0.98
        assert 1.0 <= p["corridor_width_m_mean"] <= 3.2  # configured 1.6-2.6 m minus half walls
        assert p["room_area_m2_mean"] > 4.0
    agg = aggregate_statistics(per)
    table = statistics_table(agg)
    assert str(KTH_REFERENCE["rooms"]) in table and "rooms per plan" in table
    assert agg["plans"] == 3 and agg["rooms"] == sum(p["rooms"] for p in per)
