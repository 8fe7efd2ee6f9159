"""ctramp-select-default's ranking rule (ctramp_nav_eval.selection) on synthetic rows: the score is
the mean share of map sharing's gain, experiments where map sharing gains nothing are left out,
offline guards disqualify, references are never chosen, ties go to the higher SPL."""
from __future__ import annotations

import json
import math

import pytest

from ctramp_nav_eval.selection import closed_loop_score, offline_guards, rank_candidates, winner
from ctramp_nav_eval.variants import Candidate

N_BOOT = 200
SEEDS = range(5_000_000, 5_000_006)
BASE = {"goals_default": 100.0, "goals_dense": 100.0, "explore": 100.0}


def _rows(variant: str, times: dict[str, float], spl: float = 0.5, seeds=SEEDS) -> list[dict]:
    """Rows of one variant: time per experiment (the same in every environment, +1 s per seed so
    the medians are well defined), censored goal times and exploration times to the coverage goal."""
    rows = []
    for k, s in enumerate(seeds):
        for exp, setting in (("goals_default", "default"), ("goals_dense", "dense")):
            if exp in times:
                rows.append({"experiment": "goals", "setting": setting, "seed": s, "robot": "robot1",
                             "goal_index": 0, "variant": variant, "time_censored_s": times[exp] + k,
                             "spl": spl, "success": True, "collisions": 0})
        if "explore" in times:
            rows.append({"experiment": "explore", "setting": "default", "seed": s, "variant": variant,
                         "time_to_goal_s": times["explore"] + k, "time_limit_s": 150.0, "collisions": 0})
    return rows


def _baselines(share: dict[str, float]) -> list[dict]:
    goals = _rows("own", {k: v for k, v in BASE.items() if k != "explore"})
    explore = _rows("nearest_frontier", {"explore": BASE["explore"]})
    return goals + explore + _rows("map_share", share)


def _gained(fraction_of_share: float, share: dict[str, float]) -> dict[str, float]:
    """Times that recover this fraction of map sharing's gain in every experiment."""
    return {e: BASE[e] - fraction_of_share * (BASE[e] - t) for e, t in share.items()}


SHARE = {"goals_default": 50.0, "goals_dense": 60.0, "explore": 80.0}


def _m(mean: float) -> dict:
    """One metric as the offline benchmark summarises it (mean and 95 % CI over environments)."""
    return {"mean": mean, "lo": mean - 0.01, "hi": mean + 0.01, "n_envs": 30}


PASSING = {"val": {"region_precision": _m(0.9), "terrain_mae_both_ground_m": _m(0.02),
                   "same_cells_terrain_mae_both_ground_m": _m(0.08)}}


def test_the_score_is_the_mean_share_of_map_sharings_gain():
    rows = _baselines(SHARE) + _rows("half", _gained(0.5, SHARE)) + _rows("worse", _gained(-0.25, SHARE))
    score, ci, exps = closed_loop_score(rows, "half", N_BOOT)
    assert set(exps) == {"goals_default", "goals_dense", "explore"}
    assert all(e.n == len(SEEDS) for e in exps.values())
    assert score == pytest.approx(0.5, abs=0.02) and ci[0] <= score <= ci[1]
    assert exps["goals_default"].reference_gain == pytest.approx(1 - 52.5 / 102.5)
    assert closed_loop_score(rows, "worse", N_BOOT)[0] < 0.0      # slower than no prediction


def test_an_experiment_where_map_sharing_gains_nothing_is_left_out():
    share = {**SHARE, "explore": 99.0}                                # map sharing: ~1 % faster only
    times = {**_gained(0.5, SHARE), "explore": 60.0}                  # a big exploration gain, ignored
    rows = _baselines(share) + _rows("cand", times)
    score, _, exps = closed_loop_score(rows, "cand", N_BOOT)
    assert math.isnan(exps["explore"].ratio) and exps["explore"].gain > 0.3
    assert score == pytest.approx(0.5, abs=0.02)
    flat = _baselines({e: BASE[e] for e in BASE}) + _rows("cand", times)
    assert math.isnan(closed_loop_score(flat, "cand", N_BOOT)[0])    # no experiment left: no score


def test_only_units_every_variant_has_are_paired():
    rows = _baselines(SHARE) + _rows("cand", _gained(0.5, SHARE), seeds=list(SEEDS)[:3])
    _, _, exps = closed_loop_score(rows, "cand", N_BOOT)
    assert {e.n for e in exps.values()} == {3}


def test_ranking_guards_references_and_the_spl_tie_break():
    cands = [Candidate("strong", "fill_residual"), Candidate("good_spl", "vae_cl"), Candidate("low_spl", "vae"),
             Candidate("plain_fill", "nearest"), Candidate("hallucinates", "vae_traj_raster")]
    rows = (_baselines(SHARE) + _rows("strong", _gained(0.8, SHARE), spl=0.4)
            + _rows("good_spl", _gained(0.5, SHARE), spl=0.7) + _rows("low_spl", _gained(0.5, SHARE), spl=0.6)
            + _rows("plain_fill", _gained(0.95, SHARE)) + _rows("hallucinates", _gained(0.9, SHARE)))
    bad = {"val": {**PASSING["val"], "region_precision": _m(0.8)}}
    offline = {"strong": PASSING, "good_spl": PASSING, "low_spl": PASSING, "hallucinates": bad}
    ranked = rank_candidates(rows, cands, offline, N_BOOT)
    assert [s.name for s in ranked] == ["strong", "good_spl", "low_spl", "plain_fill", "hallucinates"]
    assert winner(ranked).name == "strong" and [s.rank for s in ranked] == [1, 2, 3, 4, 5]
    by = {s.name: s for s in ranked}
    assert not by["plain_fill"].eligible and "reference" in by["plain_fill"].note     # the best score, never chosen
    assert not by["hallucinates"].eligible and "region precision 0.800 < 0.85" in by["hallucinates"].note
    assert by["good_spl"].spl_mean == pytest.approx(0.7) and by["strong"].goals_reached == (12, 12)
    # without the strong one, the equal scores go to the higher SPL
    assert winner(rank_candidates(rows, cands[1:3], offline, N_BOOT)).name == "good_spl"


def test_offline_guards():
    assert offline_guards(True, PASSING).status == "passed"
    worse_ground = {"val": {**PASSING["val"], "terrain_mae_both_ground_m": _m(0.09)}}
    g = offline_guards(True, worse_ground)
    assert g.status == "failed" and "0.0900 m > the same-cells nearest fill's 0.0800 m" in g.failures[0]
    assert offline_guards(True, {}).status == "not checked"
    assert offline_guards(False, worse_ground).status == "not applied"


def test_without_offline_data_the_winner_is_provisional():
    rows = _baselines(SHARE) + _rows("cand", _gained(0.5, SHARE))
    best = winner(rank_candidates(rows, [Candidate("cand", "fill_residual")], None, N_BOOT))
    assert best is not None and "provisional" in best.note
    assert winner(rank_candidates(rows, [Candidate("cand", "nearest")], None, N_BOOT)) is None


def test_the_report_names_the_winner_the_change_that_would_ship_it_and_the_card_sentence(tmp_path):
    from ctramp_nav_eval.selection_report import changes, write_selection
    from ctramp_navigation.prediction_costmap import PredictionCostConfig
    shipped = Candidate("shipped", "fill_residual")
    assert changes(shipped) == []                                     # the default as it is: nothing to change
    other = Candidate("other", "vae_cl", fill=(("region_threshold", 0.55),), unknown_cost=(("goals", 1.0),),
                      prediction_cost=PredictionCostConfig(lethal_probability=0.7))
    lines = changes(other)
    assert lines[0].endswith('constants.py: DEFAULT_PREDICTION_METHOD = "vae_cl"')
    assert lines[1].startswith('models/vae_cl/ensemble.json: "region_threshold": 0.55 (now ')
    assert lines[2].endswith('TASK_UNKNOWN_COST = {"waypoints": 1, "patrol": 1, "explore": 0}')
    assert "lethal_probability = 0.7" in lines[3] and len(lines) == 4
    rows = _baselines(SHARE) + _rows("other", _gained(0.6, SHARE)) + _rows("shipped", _gained(0.4, SHARE))
    ranked = rank_candidates(rows, [shipped, other], {"other": PASSING, "shipped": PASSING}, N_BOOT)
    context = {"command": "ctramp-select-default --envs 6", "date": "2026-12-20", "commit": "abc1234",
               "cpu": "a CPU", "seeds": "5,000,000-5,000,005", "envs": 6, "runs": "runs.jsonl", "n_candidates": 2,
               "offline": {"other": PASSING, "shipped": PASSING},
               "offline_sets": [{"name": "val", "what": "val split", "n_envs": 2}], "errors": []}
    record = write_selection(tmp_path, ranked, {"other": other, "shipped": shipped}, context)
    assert record["winner"] == "other" and record["changes"] == lines
    md = (tmp_path / "selection.md").read_text()
    assert "| 1 | other | vae_cl | region_threshold 0.55 | unknown_cost goals 1, lethal_probability 0.7 | 0.60" in md
    assert "| 2 | shipped | fill_residual | as stored | task defaults | 0.40" in md
    assert "**other**" in md and f"- `{lines[0]}`" in md
    assert "> Chosen as the default by `ctramp-select-default` on 2026-12-20 (commit abc1234" in md
    assert "region precision 0.900, terrain MAE on both-ground cells 0.0200 m" in record["model_card"]
    first = json.loads((tmp_path / "selection.json").read_text())["candidates"][0]
    assert first["name"] == "other" and first["score"] == pytest.approx(0.6, abs=0.02)
