"""Teams in the closed loop, on tiny unseen environments: two-robot rows as before, three-robot goal
reaching and exploration with fused predictions, and what the radio settings let robots hear."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

import ctramp_nav_eval.team_prediction as team_prediction
from ctramp_nav_eval.goal_phase_a import run_phase_a
from ctramp_nav_eval.goal_reaching import GoalConfig, heard_by, run_goal_env
from ctramp_nav_eval.nav_sim import clearance_to_obstacles_m, make_environment
from ctramp_nav_eval.team_exploration import ExploreConfig, run_explore

FIXTURES = Path(__file__).parent / "fixtures"
SEED = 1_000_003
SMALL_GOALS = dict(phase_a_s=12.0, goal_timeout_s=6.0, goal_min_dist_m=3.0, variants=("own", "nearest", "map_share"))


@pytest.fixture
def fusion_calls(monkeypatch) -> list[int]:
    """How many peer predictions each fuse_predictions call got."""
    calls: list[int] = []
    fuse = team_prediction.fuse_predictions
    monkeypatch.setattr(team_prediction, "fuse_predictions",
                        lambda own, preds: calls.append(len(preds)) or fuse(own, preds))
    return calls


def _same_fields(fixture: list[dict], rows: list[dict]) -> None:
    assert len(rows) == len(fixture)
    for old, new in zip(fixture, rows):
        assert {k: new.get(k) for k in old} == old


@pytest.mark.slow
def test_two_robots_with_default_options_give_the_rows_they_always_gave():
    """Rows recorded before teams, SPL and radio settings existed (same seed and config): every
    field they had is unchanged; the new ones say it was the default setting."""
    rows = run_goal_env(SEED, GoalConfig(**SMALL_GOALS))
    _same_fields(json.loads((FIXTURES / "goal_rows_two_robots_1000003.json").read_text()), rows)
    for r in rows:
        assert (r["robots"], r["robot"], r["comm_range_m"], r["link_loss"]) == (2, "robot1", None, 0.0)
        assert r["shortest_m"] >= r["straight_m"] and 0.0 <= r["spl"] <= 1.0
    ex = run_explore(SEED, "map_share", ExploreConfig(time_limit_s=12.0, sample_period_s=1.0))
    _same_fields(json.loads((FIXTURES / "explore_rows_two_robots_1000003.json").read_text()), [ex])
    assert (ex["robots"], ex["comm_range_m"], ex["link_loss"]) == (2, 10.0, 0.0)


@pytest.mark.slow
def test_three_robot_goals_every_robot_has_a_goal_and_fuses_its_peers(fusion_calls):
    rows = run_goal_env(SEED, GoalConfig(**{**SMALL_GOALS, "goal_timeout_s": 4.0}, robots=3, comm_range_m=40.0))
    by = {(r["variant"], r["robot"]): r for r in rows}
    assert set(by) == {(v, f"robot{k}") for v in SMALL_GOALS["variants"] for k in (1, 2, 3)}
    goals = {r["robot"]: tuple(r["goal_xy"]) for r in rows}
    assert len(set(goals.values())) == 3                       # a goal of its own each
    for r in rows:
        assert (r["robots"], r["comm_range_m"]) == (3, 40.0) and r["shortest_m"] > 0.0
        assert r["peers_heard"] >= 1                            # 40 m: everyone in range at some point
        assert r["goal_xy"] == list(goals[r["robot"]])          # the same goal in every variant
    assert by[("nearest", "robot1")]["peers_fused_max"] == 2    # robot 1 heard both drivers
    assert all(by[("map_share", f"robot{k}")]["peers_fused_max"] == 2 for k in (1, 2, 3))
    assert fusion_calls and max(fusion_calls) == 2


@pytest.mark.slow
def test_three_robot_exploration_fuses_every_peer_in_range(fusion_calls):
    cfg = ExploreConfig(time_limit_s=4.0, sample_period_s=1.0, robots=3)
    for variant in ("predicted", "map_share"):
        fusion_calls.clear()
        ex = run_explore(SEED, variant, cfg)
        assert ex["robots"] == 3 and len(ex["path_m"]) == len(ex["peers_fused_max"]) == 3
        assert ex["coverage"][-1] > ex["coverage"][0] > 0.0
        assert max(ex["peers_fused_max"]) == 2 and min(ex["peers_fused_max"]) >= 1   # they start together
        assert fusion_calls and max(fusion_calls) == 2
        assert ex["bytes"] > 0


def _phase_a_heard(comm_range_m: float, link_loss: float = 0.0) -> list:
    seed = 1_000_000   # robot 2 comes within 8 m of robot 1 in 12 s; robot 3 stays 12-17 m away
    cfg = GoalConfig(phase_a_s=12.0, robots=3, comm_range_m=comm_range_m, link_loss=link_loss)
    terrain, region = make_environment(seed, cfg.settings)
    phase = run_phase_a(seed, cfg, terrain, region, clearance_to_obstacles_m(terrain.obstacle_mask,
                                                                             terrain.resolution_m))
    return [heard_by(phase, k) for k in range(3)]


@pytest.mark.slow
def test_comm_range_and_link_loss_change_what_robots_hear():
    short, long = _phase_a_heard(5.0), _phase_a_heard(20.0)
    assert short[0].points < long[0].points and long[0].peers == 2
    assert sum(h.points for h in short) < sum(h.points for h in long)
    lost = _phase_a_heard(40.0, link_loss=1.0)
    assert all(h.points == 0 and h.peers == 0 and h.maps_heard == 0 and h.trajectory_bytes == 0 for h in lost)
