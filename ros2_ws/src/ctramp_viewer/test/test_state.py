"""ViewerState: figures, versions, image cache, the page's snapshot, bad goal_status JSON."""
from __future__ import annotations

import json

import numpy as np

from ctramp_viewer.relay_links import LinkInfo
from ctramp_viewer.state import Series, ViewerState, decimate


def half_known(n: int = 8) -> np.ndarray:
    e = np.full((n, n), np.nan, np.float32)
    e[: n // 2] = 0.1
    return e


def test_coverage_info_gain_and_versions() -> None:
    st = ViewerState()
    changes = []
    st.on_change = changes.append
    st.set_elevation("robot1", half_known(), 0.5, (0.0, 0.0), 10.0)
    r = st.robots["robot1"]
    assert r.coverage == 0.5 and r.versions == {"working": 1, "observed": 1, "predicted": 0, "obstacles": 0}
    pred = np.full((8, 8), 0.2, np.float32)
    pred[7] = np.nan
    st.set_prediction("robot1", pred, np.ones((8, 8), np.float32), 11.0)
    assert abs(r.info_gain - (56 - 32) / 64) < 1e-9 and r.versions["predicted"] == 1 and r.versions["working"] == 2
    st.set_obstacles("robot1", np.zeros((8, 8), np.int8), "working")
    assert r.versions["obstacles"] == 1 and changes == ["robot1"] * 3
    assert r.coverage_series.points == [(10.0, 0.5)] and len(r.info_gain_series.points) == 1


def test_layer_image_is_cached_per_version_and_none_without_data() -> None:
    st = ViewerState()
    st.add_robot("robot2")
    assert st.layer_image("robot2", "working") == (0, None, None)
    assert st.layer_image("nobody", "working") == (0, None, None)
    st.set_elevation("robot2", half_known(), 0.5, (0.0, 0.0), 3.0)
    v1, png1, stamp = st.layer_image("robot2", "working")
    assert v1 == 1 and png1 and stamp == 3.0
    assert st.layer_image("robot2", "working")[1] is png1  # same version: the cached bytes
    assert st.layer_image("robot2", "predicted")[1] is None
    assert st.layer_image("robot2", "obstacles")[1] is None


def test_snapshot_is_json_and_works_without_maps() -> None:
    st = ViewerState()
    st.add_robot("robot1")
    st.set_trajectory("robot1", np.array([[1.0, 2.0], [3.0, 4.0]], np.float32))
    st.set_plan("robot1", np.array([[3.0, 4.0], [5.0, 6.0]], np.float32))
    assert st.set_goal_status("robot1", json.dumps({"goal_xy": [5, 6], "state": "active"}))
    st.set_links([LinkInfo("robot1", "robot2", True, 3.0, 10, 9, 1, 2)])
    for k in range(5):
        st.set_clock(100.0 + k, wall_s=float(k))
    snap = json.loads(json.dumps(st.snapshot()))
    r = snap["robots"]["robot1"]
    assert r["has_map"] is False and r["coverage"] is None and r["pose"] == [3.0, 4.0]
    assert r["goal"] == [5.0, 6.0] and r["goal_state"] == "active" and r["grid"]["width"] == 256
    assert snap["links"][0]["in_range"] is True and abs(snap["rtf"] - 1.0) < 1e-9


def test_bad_goal_status_changes_nothing() -> None:
    st = ViewerState()
    for text in ("not json", "[1, 2]", json.dumps({"goal_xy": [1]}), json.dumps({"goal_xy": "x"})):
        assert st.set_goal_status("robot1", text) is False
    assert "robot1" not in st.robots


def test_series_thins_and_restarts_when_time_goes_back() -> None:
    s = Series(max_points=40)
    for k in range(200):
        s.append(float(k), 1.0)
    assert len(s.points) <= 40 and s.points[0][0] == 0.0 and s.points[-1][0] == 199.0
    s.append(5.0, 2.0)
    assert s.points == [(5.0, 2.0)]


def test_decimate_keeps_the_last_point() -> None:
    xy = np.arange(2000, dtype=np.float32).reshape(-1, 2)
    out = decimate(xy, 100)
    assert len(out) <= 100 and np.array_equal(out[-1], xy[-1]) and np.array_equal(out[0], xy[0])
    assert decimate(xy[:5], 100) is not None and len(decimate(xy[:5], 100)) == 5
