"""Candidates as variants of ctramp-nav-eval: today's variants give the rows they gave before
candidates existed, a candidate equal to the default gives the default's rows, fill overrides
change the prediction (never the model files), and navigator settings reach the navigator."""
from __future__ import annotations

import hashlib
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ctramp_nav_eval import cli, units
from ctramp_nav_eval.goal_reaching import GoalConfig, run_goal_env
from ctramp_nav_eval.nav_sim import SimRobot, SimSettings
from ctramp_nav_eval.team_exploration import ExploreConfig, run_explore
from ctramp_nav_eval.variants import Candidate, PredictionSource
from ctramp_navigation.prediction_costmap import PredictionCostConfig
from ctramp_sim.terrain import TerrainConfig, generate_terrain

ROOT = Path(__file__).resolve().parents[4]
MODELS = ROOT / "models"
FIXTURE = Path(__file__).parent / "fixtures" / "variant_rows_1000003.json"
SEED = 1_000_003


def _default_model_sha256() -> str:
    """Of the shipped default model's files, as the fixture recorded it."""
    h = hashlib.sha256()
    for f in sorted((MODELS / "fill_residual").iterdir()):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _as_json(rows: list[dict]) -> list[dict]:
    return json.loads(json.dumps(rows))


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_todays_variants_give_the_rows_they_gave_and_a_candidate_like_the_default_gives_the_defaults():
    fixture = json.loads(FIXTURE.read_text())
    same = Candidate("same_as_default", "fill_residual", model_dir=str(MODELS))
    goals = _as_json(run_goal_env(SEED, GoalConfig(
        settings=SimSettings(unknown_cost=2.0), phase_a_s=30.0, goal_timeout_s=15.0, goal_min_dist_m=3.0,
        variants=("own", "nearest", "default", "map_share", same.name), model_dir=str(MODELS), candidates=(same,))))
    explore = _as_json([run_explore(SEED, v, ExploreConfig(time_limit_s=40.0, sample_period_s=1.0,
                                                           model_dir=str(MODELS), candidates=(same,)))
                        for v in ("nearest_frontier", "predicted", same.name)])
    model_unchanged = _default_model_sha256() == fixture["default_model_sha256"]
    uses_model = {"default", "predicted"}
    for old, new in zip(fixture["goal_rows"] + fixture["explore_rows"], goals[:4] + explore[:2]):
        if old["variant"] in uses_model and not model_unchanged:
            continue   # the shipped weights changed since the fixture: only their rows may differ
        assert new == old
    assert [u[0] for u in units.make_units(cli.parse_args(["--envs", "2"]))] == fixture["unit_keys"]
    by = {(r["experiment"], r["variant"]): r for r in goals + explore}
    assert {**by[("goals", same.name)], "variant": "default"} == by[("goals", "default")]
    assert {**by[("explore", same.name)], "variant": "predicted"} == by[("explore", "predicted")]


def test_fill_overrides_change_the_prediction_not_the_files():
    stored = (MODELS / "fill_residual" / "ensemble.json").read_bytes()
    rng = np.random.default_rng(0)
    own = np.full((128, 128), np.nan, np.float32)
    own[40:90, 20:70] = rng.uniform(0.0, 0.3, (50, 50))
    traj = np.stack([np.linspace(5, 25, 60), np.full(60, 15.0)], axis=1)
    shipped = PredictionSource("default", str(MODELS)).predict_prediction(own, traj)
    strict = Candidate("strict", "fill_residual", str(MODELS), fill=(("obstacle_region_threshold", 0.9),
                                                                     ("region_threshold", 0.95)))
    fewer = strict.source().predict_prediction(own, traj)
    assert fewer.predicted_mask.sum() < shipped.predicted_mask.sum()
    assert not (fewer.predicted_mask & ~shipped.predicted_mask).any()
    assert (MODELS / "fill_residual" / "ensemble.json").read_bytes() == stored
    again = PredictionSource("default", str(MODELS)).predict_prediction(own, traj)   # the cached shipped one
    np.testing.assert_array_equal(again.predicted_mask, shipped.predicted_mask)
    with pytest.raises(ValueError, match="obstacle_fill_prob"):
        Candidate("bad", "fill_residual", str(MODELS), fill=(("obstacle_fill_prob", 0.0),)).source()


def test_navigator_settings_reach_the_robots_navigator():
    cost = PredictionCostConfig(min_confidence=0.2, lethal_probability=0.7, obstacle_cost=6.0)
    c = Candidate("c", "none", unknown_cost=(("goals", 1.5),), prediction_cost=cost)
    base = SimSettings(unknown_cost=2.0)
    goals, explore = c.navigator_settings(base, "goals"), c.navigator_settings(base, "explore")
    assert (goals.unknown_cost, explore.unknown_cost) == (1.5, 2.0)        # no explore cost given: the run's
    assert goals == replace(base, unknown_cost=1.5, prediction_cost=cost)
    terrain = generate_terrain(TerrainConfig(cells=64), 5)
    robot = SimRobot(0, terrain, goals, goals.lidar(SEED), np.full(terrain.shape, np.inf, np.float32))
    assert robot.nav.prediction_cfg == cost and robot.nav.cfg.costmap.unknown_cost == 1.5
    assert SimRobot(0, terrain, base, base.lidar(SEED), np.full(terrain.shape, np.inf, np.float32)
                    ).nav.prediction_cfg == PredictionCostConfig()
    assert c.source().predict(np.zeros((8, 8), np.float32), np.zeros((9, 2)), None) is None
    assert c.digest != Candidate("c", "none").digest


def test_a_variant_that_is_neither_built_in_nor_a_candidate_is_refused():
    with pytest.raises(ValueError, match="neither"):
        GoalConfig(variants=("own", "telepathy"))
    with pytest.raises(ValueError, match="or a candidate"):
        run_explore(SEED, "telepathy", ExploreConfig())
