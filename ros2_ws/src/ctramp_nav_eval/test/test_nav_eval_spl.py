"""SPL (success weighted by path length): the formula, and the report's SPL columns, targets and team sections."""
from __future__ import annotations

import json

import pytest

from ctramp_nav_eval.goal_reaching import path_length_m, spl
from ctramp_nav_eval.report import write_report


def test_spl_on_known_values():
    assert spl(True, 10.0, 12.5) == pytest.approx(0.8)      # drove 25 % more than the shortest path
    assert spl(True, 10.0, 10.0) == 1.0
    assert spl(True, 10.0, 9.7) == 1.0                      # stopped within the goal tolerance: P < L
    assert spl(False, 10.0, 10.0) == 0.0                    # a failure scores 0 however it drove
    assert spl(True, 0.0, 3.0) == 1.0                       # degenerate goal at the start
    assert path_length_m([[0, 0], [3, 4], [3, 10]]) == pytest.approx(11.0)
    assert path_length_m([[1, 1]]) == 0.0


def _goal_row(seed: int, variant: str, t: float, spl_value: float | None, **team) -> dict:
    row = {"experiment": "goals", "setting": "default", "seed": seed, "density": 0.12, "variant": variant,
           "goal_xy": [1.0, 2.0], "crossing_cells": 3, "straight_m": 8.0, "success": True, "outcome": "reached",
           "unknown_cost": 2.0, "time_s": t, "time_censored_s": t, "path_m": 10.0, "replans": 2, "recoveries": 0,
           "collisions": 0, "bytes": {"own": 0, "map_share": 262_000}.get(variant, 4_000), "peer_points": 60,
           "goal_index": 0, **team}
    if spl_value is not None:
        row["spl"] = spl_value
    return row


def _write_runs(tmp_path, rows: list[dict]) -> str:
    with (tmp_path / "runs.jsonl").open("w") as fh:
        fh.write(json.dumps({"key": "goals/x", "wall_s": 1.0, "error": "", "rows": rows}) + "\n")
    write_report(tmp_path, {"goal_timeout": 90.0})
    return (tmp_path / "report.md").read_text()


def _table_row(report: str, section: str, variant: str) -> list[str]:
    text = report[report.index(section):]
    line = next(ln for ln in text.splitlines() if ln.startswith(f"| {variant} |"))
    return [c.strip() for c in line.strip("|").split("|")]


def test_report_spl_columns_paired_difference_and_target(tmp_path):
    own = [0.5, 0.6, 0.4, 0.7, 0.5, 0.6]
    gain = [0.1, 0.15, 0.2, 0.25, 0.12, 0.08]   # no ties: the exact Wilcoxon p, 2 / 2**6
    spls = {"own": own, "default": [o + g for o, g in zip(own, gain)], "map_share": [0.9] * 6}
    rows = [_goal_row(1_000_000 + i, v, 40.0 - 5 * (v != "own"), s[i]) for v, s in spls.items() for i in range(6)]
    report = _write_runs(tmp_path, rows)
    header = next(ln for ln in report.splitlines() if ln.startswith("| variant | success"))
    assert header.rstrip().endswith("| SPL (mean) | paired SPL diff vs own (mean) | SPL Wilcoxon p |")
    cells = _table_row(report, "### Goal reaching, default", "default")
    assert cells[11].startswith("0.700 [")                          # mean of default's SPL, with its CI
    assert cells[12].startswith("0.150 [")                          # mean paired difference, with its CI
    assert cells[13] == "0.031"                                      # 6 positive paired differences, exact
    assert "SPL >= own's + 0.05 (means): 0.700 vs 0.550 (paired +0.150) -- **met**" in report
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["goals_default"]["default"]["spl_mean"] == pytest.approx(0.7)


def test_rows_from_before_spl_report_a_dash_and_no_spl_target(tmp_path):
    rows = [_goal_row(1_000_000 + i, v, 40.0, None) for v in ("own", "default", "map_share") for i in range(3)]
    report = _write_runs(tmp_path, rows)
    assert _table_row(report, "### Goal reaching, default", "default")[11:] == ["-", "-", "-"]
    assert "SPL >=" not in report and "Targets:" in report


def test_report_has_a_section_per_team_setting_and_keeps_the_default_title(tmp_path):
    rows = [_goal_row(1_000_000 + i, v, 40.0, 0.5) for v in ("own", "default") for i in range(3)]
    for comm in (5.0, 20.0):
        rows += [_goal_row(1_000_000 + i, v, 40.0, 0.5, robots=3, robot=f"robot{k}", comm_range_m=comm,
                           link_loss=0.2) for v in ("own", "default") for i in range(3) for k in (1, 2, 3)]
    report = _write_runs(tmp_path, rows)
    assert "### Goal reaching, default obstacle density (0.12), 3 environments, 1 goal each" in report
    for comm in (5, 20):
        title = (f"### Goal reaching, default obstacle density (0.12), 3 robots, comm range {comm} m, "
                 "link loss 0.2, 3 environments, 9 goals (one per robot)")
        assert title in report
        assert _table_row(report, title, "own")[1] == "9/9"        # pairs per (seed, robot, goal)
    assert report.index("3 environments, 1 goal each") < report.index("comm range 5 m") < report.index("range 20 m")
    assert (tmp_path / "time_to_goal_default_robots3_range5_loss0.2.png").stat().st_size > 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert {"goals_default", "goals_default_robots3_range5_loss0.2",
            "goals_default_robots3_range20_loss0.2"} <= set(summary)


def test_goal_targets_share_and_paired_difference(tmp_path):
    # own 40-45 s, default 10 s faster in every environment, map sharing 12 s faster: 10/12 = 83 % of its gain
    rows = []
    for i in range(8):
        own_t = 40.0 + i % 3
        rows += [_goal_row(1_000_000 + i, "own", own_t, 0.5), _goal_row(1_000_000 + i, "default", own_t - 10.0, 0.6),
                 _goal_row(1_000_000 + i, "map_share", own_t - 12.0, 0.7)]
    report = _write_runs(tmp_path, rows)
    assert "default recovers >= 70% of map_share's gain: 83% -- **met**" in report
    assert "paired median difference from own < 0 with its 95% CI excluding 0: -10.0 s [-10.0, -10.0] -- **met**" in report
    # a team of four is held to 60 %; a default no faster than own misses the paired-difference target
    team = {"robots": 4, "comm_range_m": 10.0, "link_loss": 0.0}
    rows = []
    for i in range(6):
        for k in range(1, 5):
            rows += [_goal_row(1_000_000 + i, v, t, 0.5, robot=f"robot{k}", **team)
                     for v, t in (("own", 40.0), ("default", 40.0), ("map_share", 30.0))]
    report = _write_runs(tmp_path, rows)
    assert "default recovers >= 60% of map_share's gain: 0% -- **missed**" in report
    assert "paired median difference from own < 0 with its 95% CI excluding 0: +0.0 s [0.0, 0.0] -- **missed**" in report


def _explore_row(seed: int, variant: str, t: float) -> dict:
    return {"experiment": "explore", "seed": seed, "variant": variant, "density": 0.12, "unknown_cost": 0.0,
            "time_limit_s": 150.0, "coverage_goal": 0.8, "time_to_goal_s": t, "times_s": [0.0, t],
            "coverage": [0.0, 0.8], "end": "coverage_goal", "frontiers_reached": [5, 5], "collisions": 0,
            "bytes": {"nearest_frontier": 0, "map_share": 12_000_000}.get(variant, 20_000)}


def test_exploration_targets_margin_and_share(tmp_path):
    rows = [_explore_row(1_000_000 + i, v, t) for i in range(5)
            for v, t in (("nearest_frontier", 100.0), ("predicted", 80.0), ("map_share", 75.0))]
    with (tmp_path / "runs.jsonl").open("w") as fh:
        fh.write(json.dumps({"key": "explore/x", "wall_s": 1.0, "error": "", "rows": rows}) + "\n")
    write_report(tmp_path, {"goal_timeout": 90.0})
    report = (tmp_path / "report.md").read_text()
    assert "reach the coverage goal >= 25% sooner than nearest frontier: +20.0% -- **missed**" in report
    assert "and recover >= 70% of map sharing's gain (+25.0%): 80% -- **met**" in report
