"""The status line's team coverage with maps whose origins differ (rolling maps move theirs with
their robots): each map is placed in the map frame by its origin."""
import numpy as np

from ctramp_stack.status import team_explored_fraction

RES = 0.5   # explored_mask closes gaps of 0.5 m: 1 cell, so the masks below are left as they are


def test_overlapping_maps_count_each_map_frame_cell_once() -> None:
    a = np.zeros((40, 40), bool)
    a[:, 30:] = True                    # robot1 saw x 15..20 m of its square at x 0..20
    b = np.zeros((40, 40), bool)
    b[:, :10] = True                    # robot2, whose square starts at x 10 m, saw x 10..15 m
    frac = team_explored_fraction([(a, (0.0, 0.0)), (b, (10.0, 0.0))], RES)
    assert frac == (10 + 10) * 40 / (60 * 40)   # union of the squares: x 0..30 m
    same_place = team_explored_fraction([(a, (0.0, 0.0)), (b, (0.0, 0.0))], RES)
    assert same_place == np.mean(a | b)          # one fixed geometry: the share of the union


def test_maps_apart_are_counted_each_on_their_own() -> None:
    a = np.zeros((20, 20), bool)
    a[:10] = True
    b = np.ones((20, 20), bool)
    frac = team_explored_fraction([(a, (0.0, 0.0)), (b, (150.0, 0.0))], RES)
    assert frac == (200 + 400) / 800


def test_a_map_off_the_lattice_is_left_out() -> None:
    a = np.ones((20, 20), bool)
    b = np.zeros((20, 20), bool)
    assert team_explored_fraction([(a, (0.0, 0.0)), (b, (0.25, 0.0))], RES) == 1.0
    assert team_explored_fraction([], RES) is None
