"""Navigator progress checkpoints (no rclpy): round trip, refusals by name, going on at the goal."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ctramp_common.atomic_file import CheckpointError
from ctramp_navigation.exploration import Explorer
from ctramp_navigation.navigator import Navigator, NavState
from ctramp_navigation.progress_checkpoint import (NavProgress, ProgressCheckpointer, apply_progress,
                                                   capture_progress, load_progress, progress_path, save_progress)

ROUTE = np.array([[2.0, 2.0], [8.0, 2.0], [8.0, 8.0]])
STATS = {"plans": 4, "plan_failures": 0, "recoveries": 1, "reached": 1, "skipped": 0}


def progress(**kw) -> NavProgress:
    base = dict(robot_id="robot1", task="waypoints", waypoints=ROUTE, goal_index=1, finished=False, routes=0,
                stats=dict(STATS), frontiers_reached=0)
    return NavProgress(**{**base, **kw})


def test_round_trip_and_the_navigator_goes_on_at_the_saved_goal(tmp_path: Path) -> None:
    path = progress_path(tmp_path, "robot1")
    save_progress(path, progress())
    got = load_progress(path, "robot1", "waypoints", ROUTE)
    assert got.goal_index == 1 and got.stats == STATS and np.array_equal(got.waypoints, ROUTE)
    nav = Navigator()
    apply_progress(got, nav, None)
    assert nav.goal_index == 1 and nav.goal_xy == (8.0, 2.0) and nav.state is NavState.ACTIVE
    assert nav.stats["reached"] == 1 and nav.stats["recoveries"] == 1
    again = capture_progress("robot1", "waypoints", nav, None, 0)
    assert again.key() == got.key()


def test_sampled_route_is_restored_without_the_parameter_and_a_finished_route_stays_finished(tmp_path) -> None:
    path = progress_path(tmp_path, "robot2")
    save_progress(path, progress(robot_id="robot2", task="patrol", goal_index=2, finished=True, routes=3))
    got = load_progress(path, "robot2", "patrol", np.zeros((0, 2)))   # sampled: no waypoints parameter
    nav = Navigator()
    apply_progress(got, nav, None)
    assert got.routes == 3 and nav.state is NavState.FINISHED and nav.goal_index == 2


def test_explore_keeps_only_the_counters(tmp_path: Path) -> None:
    path = progress_path(tmp_path, "robot1")
    save_progress(path, progress(task="explore", waypoints=np.zeros((0, 2)), goal_index=0, frontiers_reached=4))
    nav = Navigator()
    explorer = Explorer(nav)
    apply_progress(load_progress(path, "robot1", "explore", np.zeros((0, 2))), nav, explorer)
    assert explorer.reached == 4 and nav.stats["reached"] == 1 and nav.state is NavState.IDLE


@pytest.mark.parametrize("change, message", [
    (dict(robot_id="robot2"), "belongs to robot 'robot2'"),
    (dict(task="patrol"), "is for task 'patrol'"),
    (dict(waypoints=ROUTE[:2], goal_index=0), "another route"),
])
def test_another_robot_task_or_route_is_refused_by_name(tmp_path: Path, change, message) -> None:
    path = progress_path(tmp_path, "robot1")
    save_progress(path, progress(**change))
    with pytest.raises(CheckpointError, match=message):
        load_progress(path, "robot1", "waypoints", ROUTE)


@pytest.mark.parametrize("edit, message", [
    (lambda b: b.update(format_version=2), "format version 2"),
    (lambda b: b.update(goal_index=7), "goal index 7"),
    (lambda b: b.update(goal_index=True), "field 'goal_index'"),
    (lambda b: b.update(waypoints=[[1.0, 2.0, 3.0]]), "not \\(x, y\\) pairs"),
    (lambda b: b["stats"].pop("reached"), "counters"),
    (lambda b: b["stats"].update(reached=-1), "counters"),
    (lambda b: b.update(routes=-2), "negative"),
])
def test_corrupt_fields_are_refused_by_name(tmp_path: Path, edit, message) -> None:
    path = progress_path(tmp_path, "robot1")
    save_progress(path, progress())
    body = json.loads(path.read_text())
    edit(body)
    path.write_text(json.dumps(body))
    with pytest.raises(CheckpointError, match=message):
        load_progress(path, "robot1", "waypoints", ROUTE)


@pytest.mark.parametrize("content", [b"", b"{\"format_version\": 1, \"robot", b"[1, 2]", b"NaN"])
def test_truncated_or_non_object_files_are_refused(tmp_path: Path, content: bytes) -> None:
    path = progress_path(tmp_path, "robot1")
    path.write_bytes(content)
    with pytest.raises(CheckpointError, match="robot1.navigator.json"):
        load_progress(path, "robot1", "waypoints", ROUTE)


def test_checkpointer_moves_a_refused_file_aside_and_saves_only_changes(tmp_path: Path) -> None:
    ck = ProgressCheckpointer(tmp_path, "robot1")
    assert ck.restore("waypoints", ROUTE) is None                       # none yet
    assert ck.save_if_changed(progress()) and not ck.save_if_changed(progress())
    assert ck.save_if_changed(progress(goal_index=2)) and ck.saves == 2
    assert ck.restore("waypoints", ROUTE).goal_index == 2
    with pytest.raises(CheckpointError, match="moved aside to robot1.navigator.json.refused"):
        ck.restore("patrol", ROUTE)
    assert (tmp_path / "robot1.navigator.json.refused").exists() and not ck.path.exists()


def test_navigator_refuses_an_inconsistent_restore() -> None:
    nav = Navigator()
    with pytest.raises(ValueError, match="goal index 3"):
        nav.restore_progress(ROUTE, 3, False, STATS)
    with pytest.raises(ValueError, match="counters"):
        nav.restore_progress(ROUTE, 0, False, {"reached": 1})
