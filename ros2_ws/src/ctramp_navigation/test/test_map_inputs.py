"""grid_problem names what is wrong with a map; status_body carries the goal_status fields."""
import math

import pytest

from ctramp_navigation.map_inputs import ahead_of_clock, grid_problem, status_body

GOOD = dict(resolution_m=0.1, origin_xy=(0.0, 0.0), width=2, height=2, data=[0, 100, -1, 0],
            frame_id="map", expected_frame="map", stamp_s=10.0, now_s=10.0)


@pytest.mark.parametrize("change, reason", [
    (dict(resolution_m=math.nan), "not finite and positive"),
    (dict(resolution_m=0.0), "not finite and positive"),
    (dict(origin_xy=(math.inf, 0.0)), "not finite and positive"),
    (dict(width=3), "3x2 cells but 4 values"),
    (dict(data=[], width=0), "cells but 0 values"),
    (dict(frame_id="odom"), "frame 'odom'"),
    (dict(data=[0, 101, 0, 0]), "outside -1..100"),
    (dict(stamp_s=100.0), "ahead of the clock"),
])
def test_grid_problem_names_the_fault(change: dict, reason: str) -> None:
    assert grid_problem(**GOOD) == ""
    assert reason in grid_problem(**{**GOOD, **change})


def test_no_clock_skips_the_stamp_check_and_status_body() -> None:
    assert grid_problem(**{**GOOD, "stamp_s": 1e6, "now_s": 0.0}) == ""
    body = status_body("active", 1, [2.0, 3.0], "", {"reached": 1, "skipped": 0, "recoveries": 2}, 3, "obstacles",
                       "patrol", True, None, 12.34567)
    assert body["state"] == "active" and body["recoveries"] == 2 and body["stamp_s"] == 12.346


def test_ahead_of_clock_needs_a_running_clock() -> None:
    assert ahead_of_clock(1e6, 10.0) and not ahead_of_clock(14.0, 10.0)
    assert not ahead_of_clock(1e6, 0.0) and not ahead_of_clock(None, 10.0)
