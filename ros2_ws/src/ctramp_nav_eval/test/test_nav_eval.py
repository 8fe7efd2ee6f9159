"""ctramp-nav-eval on one tiny unseen environment: both experiments run, rows and report are written."""
import json
from dataclasses import replace

import pytest

from ctramp_nav_eval import cli, units
from ctramp_nav_eval.goal_reaching import GoalConfig, run_goal_env
from ctramp_nav_eval.report import median_ci, write_report
from ctramp_nav_eval.team_exploration import ExploreConfig, run_explore, time_to_coverage

SEED = 1_000_003


def test_median_ci_and_time_to_coverage():
    m, lo, hi, n = median_ci([1.0, 2.0, 3.0, float("nan"), 10.0])
    assert (m, n) == (2.5, 4) and lo <= m <= hi
    assert time_to_coverage([0, 2, 4], [0.1, 0.5, 0.9], 0.8) == 4
    assert time_to_coverage([0, 2], [0.1, 0.5], 0.8) != time_to_coverage([0, 2], [0.1, 0.5], 0.8)  # NaN


@pytest.mark.slow
def test_tiny_environment_end_to_end(tmp_path):
    goal_rows = run_goal_env(SEED, GoalConfig(phase_a_s=12.0, goal_timeout_s=3.0, goal_min_dist_m=3.0,
                                              variants=("own", "map_share")))
    assert goal_rows, "no goal qualified"
    own, share = goal_rows
    assert own["variant"] == "own" and own["bytes"] == 0 and share["bytes"] > 100_000
    assert own["goal_xy"] == share["goal_xy"]
    for r in goal_rows:
        assert set(r) >= {"time_censored_s", "path_m", "replans", "recoveries", "collisions", "success"}
    cfg = ExploreConfig(time_limit_s=4.0, sample_period_s=1.0)
    ex = run_explore(SEED, "nearest_frontier", cfg)
    assert ex["coverage"][-1] > ex["coverage"][0] > 0.0  # the team's coverage grows
    for r in goal_rows + [ex]:
        r["setting"] = "default"
    with (tmp_path / "runs.jsonl").open("w") as fh:
        fh.write(json.dumps({"key": "goals/default/x", "wall_s": 1.0, "error": "", "rows": goal_rows}) + "\n")
        fh.write(json.dumps({"key": "explore/default/x", "wall_s": 1.0, "error": "", "rows": [ex]}) + "\n")
    write_report(tmp_path, {"goal_timeout": 3.0})
    report = (tmp_path / "report.md").read_text()
    assert "Goal reaching, default" in report and "Team exploration" in report
    assert "unknown_cost 0" in report  # the config defaults the rows were made with, stated
    assert (tmp_path / "coverage_over_time.png").stat().st_size > 0
    assert len(json.loads((tmp_path / "goals.json").read_text())) == 2


def test_cli_rejects_training_seeds():
    with pytest.raises(SystemExit):
        cli.parse_args(["--seed0", "5"])


def test_cli_defaults_plan_like_the_live_navigator(monkeypatch):
    """Left unset, --unknown-cost is the live navigator's task default: 2 for goals, 0 for exploration;
    a value given is used in both experiments."""
    seen = []
    monkeypatch.setattr(units, "run_goal_env", lambda seed, cfg: seen.append(cfg) or [])
    monkeypatch.setattr(units, "run_explore", lambda seed, variant, cfg: seen.append(cfg) or {})
    for argv, expected in (([], (2.0, 0.0)), (["--unknown-cost", "0.5"], (0.5, 0.5))):
        seen.clear()
        a = cli.parse_args(argv)
        goals_unit, explore_unit = units.make_units(a)[:2]
        for unit in (goals_unit, explore_unit):
            assert not units.run_unit(unit + (a,))[3]
        assert tuple(cfg.settings.unknown_cost for cfg in seen) == expected
    assert (a.goal_timeout, a.explore_seconds) == (90.0, 150.0)
