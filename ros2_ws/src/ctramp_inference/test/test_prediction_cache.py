"""The inference node's per-peer prediction cache (no rclpy): when a peer is predicted again."""
from __future__ import annotations

import pytest

from ctramp_inference.prediction_cache import PeerPredictionCache

GEOM = ("origin", 0.1171875, 256, 256)


def test_a_new_peer_is_predicted_and_unchanged_inputs_reuse_the_prediction() -> None:
    cache = PeerPredictionCache(2.0)
    assert cache.lookup("robot2", (1, 1), GEOM, 100, 10.0) is None
    cache.store("robot2", (1, 1), GEOM, 100, 10.0, "p1")
    assert cache.lookup("robot2", (1, 1), GEOM, 100, 99.0) == "p1"     # same inputs: always current
    assert cache.next_refresh_s({"robot2": (1, 1)}) is None


def test_changed_inputs_are_held_back_until_the_refresh_period_then_predicted() -> None:
    cache = PeerPredictionCache(2.0)
    cache.store("robot2", (1, 1), GEOM, 100, 10.0, "p1")
    assert cache.lookup("robot2", (2, 2), GEOM, 120, 11.0) == "p1" and cache.reused == 1
    assert cache.next_refresh_s({"robot2": (2, 2)}) == 12.0
    assert cache.lookup("robot2", (2, 2), GEOM, 120, 12.0) is None       # due: predict again
    cache.store("robot2", (2, 2), GEOM, 120, 12.0, "p2")
    assert cache.lookup("robot2", (3, 2), GEOM, 120, 12.5) == "p2"


@pytest.mark.parametrize("geometry, n_points, now_s", [
    (("other origin", 0.1171875, 256, 256), 120, 10.5),   # another map geometry
    (GEOM, 20, 10.5),                                       # the trajectory shrank: the peer restarted
    (GEOM, 120, 9.0),                                       # the clock went back (a replayed bag)
])
def test_geometry_change_shrunk_trajectory_or_clock_jump_predict_at_once(geometry, n_points, now_s) -> None:
    cache = PeerPredictionCache(2.0)
    cache.store("robot2", (1, 1), GEOM, 100, 10.0, "p1")
    assert cache.lookup("robot2", (2, 2), geometry, n_points, now_s) is None


def test_period_zero_predicts_on_every_change_and_bad_periods_are_refused() -> None:
    cache = PeerPredictionCache(0.0)
    cache.store("robot2", (1, 1), GEOM, 100, 10.0, "p1")
    assert cache.lookup("robot2", (1, 2), GEOM, 110, 10.0) is None
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="refresh_period_s"):
            PeerPredictionCache(bad)


def test_peers_are_independent_and_forgotten_ones_are_predicted_again() -> None:
    cache = PeerPredictionCache(2.0)
    cache.store("robot2", (1, 1), GEOM, 100, 10.0, "a")
    cache.store("robot3", (1, 4), GEOM, 50, 11.0, "b")
    assert cache.next_refresh_s({"robot2": (2, 1), "robot3": (2, 5)}) == 12.0
    assert cache.next_refresh_s({"robot3": (2, 5)}) == 13.0
    cache.forget("robot2")
    assert cache.lookup("robot2", (1, 1), GEOM, 100, 10.0) is None
