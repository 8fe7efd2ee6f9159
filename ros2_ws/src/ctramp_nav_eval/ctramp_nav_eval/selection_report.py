"""ctramp-select-default's outputs: selection.md and selection.json, and the change that would ship the winner.

selection.md states the rule (ctramp_nav_eval.selection), has one table of every candidate with
its closed-loop numbers (score and gains with 95 % CIs, SPL, goals reached, collisions) and its
offline numbers per validation set (region precision, terrain MAE on both-ground cells against the
same-cells nearest fill's, with CIs), the winner, the lines of code or model files that would make
it the shipped default, and a sentence for the model card. Nothing here changes them.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

from ctramp_nav_eval.selection import (EXPERIMENTS, MIN_REFERENCE_GAIN, REGION_PRECISION_MIN, Standing, winner)
from ctramp_nav_eval.variants import Candidate

EXPERIMENT_TITLES = {"goals_default": "goal reaching (default density)", "goals_dense": "goal reaching (dense)",
                     "explore": "exploration"}
CONSTANTS = "ros2_ws/src/ctramp_common/ctramp_common/constants.py"
NAVIGATOR_PARAMS = "ros2_ws/src/ctramp_navigation/ctramp_navigation/navigator_params.py"
PREDICTION_COSTMAP = "ros2_ws/src/ctramp_navigation/ctramp_navigation/prediction_costmap.py"


def _num(x: float, digits: int = 2) -> str:
    return f"{x:.{digits}f}" if isinstance(x, (int, float)) and math.isfinite(x) else "-"


def _with_ci(x: float, ci: tuple[float, float], digits: int = 2) -> str:
    if not math.isfinite(x):
        return "-"
    return f"{x:.{digits}f}" + (f" [{ci[0]:.{digits}f}, {ci[1]:.{digits}f}]" if math.isfinite(ci[0]) else "")


def _metric(m: dict, digits: int) -> str:
    return _with_ci(m["mean"], (m["lo"], m["hi"]), digits)


def describe(c: Candidate) -> tuple[str, str]:
    """(its fill rule, its navigator settings) in words: what differs from the shipped files."""
    fill = ", ".join(f"{k} {v:g}" for k, v in c.fill) or ("as stored" if c.learned else "-")
    nav = [f"unknown_cost {e} {v:g}" for e, v in c.unknown_cost]
    cost = asdict(c.prediction_cost)
    default = asdict(type(c.prediction_cost)())
    nav += [f"{k} {v:g}" for k, v in cost.items() if v != default[k]]
    return fill, ", ".join(nav) or "task defaults"


def changes(c: Candidate) -> list[str]:
    """One line per file that would make c the shipped default ([] when it already is)."""
    from ctramp_common.constants import DEFAULT_PREDICTION_METHOD
    from ctramp_navigation.navigator_params import TASK_UNKNOWN_COST
    out = []
    if Path(c.model_dir).resolve() != Path("models").resolve():
        out.append(f"copy {c.model_dir}/{c.prediction} to models/{c.prediction}")
    if c.prediction != DEFAULT_PREDICTION_METHOD:
        out.append(f'{CONSTANTS}: DEFAULT_PREDICTION_METHOD = "{c.prediction}"')
    stored_path = Path(c.model_dir) / c.prediction / "ensemble.json"
    stored = json.loads(stored_path.read_text())["config"] if stored_path.is_file() else {}
    fill = {k: v for k, v in c.fill if stored.get(k) != v}
    if fill:
        out.append(f"models/{c.prediction}/ensemble.json: " + ", ".join(
            f'"{k}": {v:g} (now {stored.get(k)})' for k, v in fill.items()))
    costs = dict(c.unknown_cost)
    task = {"waypoints": costs.get("goals", TASK_UNKNOWN_COST["waypoints"]),
            "patrol": costs.get("goals", TASK_UNKNOWN_COST["patrol"]),
            "explore": costs.get("explore", TASK_UNKNOWN_COST["explore"])}
    if task != TASK_UNKNOWN_COST:
        out.append(f"{NAVIGATOR_PARAMS}: TASK_UNKNOWN_COST = " + "{" + ", ".join(
            f'"{k}": {v:g}' for k, v in task.items()) + "}")
    cost, default = asdict(c.prediction_cost), asdict(type(c.prediction_cost)())
    if cost != default:
        out.append(f"{PREDICTION_COSTMAP}: PredictionCostConfig defaults " + ", ".join(
            f"{k} = {v:g} (now {default[k]:g})" for k, v in cost.items() if v != default[k]))
    return out


def _offline_cells(per_set: dict[str, dict]) -> tuple[str, str]:
    if not per_set:
        return "-", "-"
    prec = "; ".join(f"{name}: {_metric(m['region_precision'], 3)}" for name, m in per_set.items())
    mae = "; ".join(f"{name}: {_metric(m['terrain_mae_both_ground_m'], 4)}"
                    + (f" / {_metric(m['same_cells_terrain_mae_both_ground_m'], 4)}"
                       if "same_cells_terrain_mae_both_ground_m" in m else "") for name, m in per_set.items())
    return prec, mae


def _row(s: Standing, c: Candidate, per_set: dict[str, dict]) -> str:
    fill, nav = describe(c)
    gains = []
    for exp in EXPERIMENTS:
        e = s.experiments.get(exp)
        gains.append("-" if e is None else f"{100 * e.gain:+.1f}% [{_num(100 * e.gain_ci[0], 1)}, "
                                           f"{_num(100 * e.gain_ci[1], 1)}] ({_num(e.ratio)}, n {e.n})")
    prec, mae = _offline_cells(per_set)
    verdict = "**winner**" if s.rank == 1 and s.eligible else ("eligible" if s.eligible else "not eligible")
    return (f"| {s.rank} | {s.name} | {c.prediction} | {fill} | {nav} | {_with_ci(s.score, s.score_ci)} | "
            + " | ".join(gains) + f" | {_num(s.spl_mean, 3)} | {s.goals_reached[0]}/{s.goals_reached[1]} | "
            f"{s.collisions} | {prec} | {mae} | {s.guards.status} | {verdict}{': ' + s.note if s.note else ''} |")


def model_card_sentence(s: Standing, c: Candidate, context: dict) -> str:
    fill, nav = describe(c)
    offline = "; ".join(f"{name}: region precision {_num(m['region_precision']['mean'], 3)}, terrain MAE on "
                        f"both-ground cells {_num(m['terrain_mae_both_ground_m']['mean'], 4)} m against the same-cells "
                        f"nearest fill's {_num(m.get('same_cells_terrain_mae_both_ground_m', {}).get('mean'), 4)} m"
                        for name, m in context["offline"].get(c.name, {}).items()) or "offline guards not checked"
    return (f"Chosen as the default by `ctramp-select-default` on {context['date']} (commit {context['commit']}, "
            f"{context['cpu']}) over {context['n_candidates']} candidates, on validation environments only "
            f"(seeds {context['seeds']}): **{c.name}** ({c.prediction}; fill rule {fill}; navigator {nav}) "
            f"recovers {_with_ci(s.score, s.score_ci)} of map sharing's gain in median time (mean over goal "
            f"reaching at two obstacle densities and two-robot exploration, {context['envs']} environments each); "
            f"offline ({offline}). Command: `{context['command']}`.")


def _clean(x):
    """NaN -> None, tuples -> lists, for strict JSON."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def write_selection(out: Path, ranked: list[Standing], candidates: dict[str, Candidate], context: dict) -> dict:
    """selection.md and selection.json in out; returns the JSON record (winner, changes, sentence)."""
    best = winner(ranked)
    c = candidates[best.name] if best else None
    lines_changed = changes(c) if c else []
    sentence = model_card_sentence(best, c, context) if best else ""
    refs = {exp: next((s.experiments[exp].reference_gain for s in ranked if exp in s.experiments), math.nan)
            for exp in EXPERIMENTS}
    md = ["# Choosing the shipped default prediction", "",
          f"Generated by `{context['command']}` on {context['date']} (commit {context['commit']}; CPU: "
          f"{context['cpu']}). Closed loop: validation seeds {context['seeds']} ({context['envs']} environments "
          f"per experiment; rows in {context['runs']}). Offline: "
          + (", ".join(f"{s['name']} ({s['what']}, {s['n_envs']} environments)" for s in context["offline_sets"])
             or "no --offline-data") + ".", "",
          "## Rule", "",
          "Closed-loop score = the mean over experiments (goal reaching at the default and the dense obstacle "
          "density, team exploration) of the candidate's median gain over its baseline (own map only; nearest "
          "frontier) / map sharing's median gain over that baseline, paired by goal or environment, times "
          f"censored at the limit; an experiment where map sharing gains under {100 * MIN_REFERENCE_GAIN:.0f} % "
          "is left out. 95 % paired bootstrap CIs over units. Offline guards (model candidates, every offline "
          f"set, means over environments): region precision >= {REGION_PRECISION_MIN}, terrain MAE on the "
          "cells both call ground <= the same-cells nearest fill's; failing one disqualifies. Candidates "
          "predicting none or nearest are references, never chosen. Order: eligible first, the score at two "
          "decimals, then mean SPL over goal rows, then the name.", "",
          "Map sharing's gain over the baseline: " + "; ".join(
              f"{EXPERIMENT_TITLES[e]} {_num(100 * g, 1)}%" for e, g in refs.items()) + ".", "",
          "## Candidates", "",
          "Gain columns: median gain over the baseline [95 % CI] (ratio to map sharing's, paired units). "
          "Offline columns per set: mean [95 % CI]; terrain MAE [m] as candidate / same-cells nearest.", "",
          "| rank | candidate | prediction | fill rule | navigator | score [95% CI] | "
          + " | ".join(f"gain, {EXPERIMENT_TITLES[e]}" for e in EXPERIMENTS)
          + " | SPL (mean) | goals reached | collisions | region precision | terrain MAE both-ground | "
            "offline guards | verdict |",
          "|" + "---|" * (13 + len(EXPERIMENTS))]
    md += [_row(s, candidates[s.name], context["offline"].get(s.name, {})) for s in ranked]
    md += ["", "## Winner", ""]
    if best is None:
        md += ["No candidate is eligible: the shipped default stays as it is.", ""]
    else:
        md += [f"**{best.name}**" + (f" ({best.note})" if best.note else "") + ".", "",
               "To make it the shipped default (this command changes nothing):", ""]
        md += [f"- `{line}`" for line in lines_changed] or ["- nothing: it is the shipped default already"]
        md += ["", "For the model card (models/README.md):", "", f"> {sentence}", ""]
    if context.get("errors"):
        md += ["## Runs that failed", ""] + [f"- {e}" for e in context["errors"]] + [""]
    record = {"command": context["command"], "date": context["date"], "commit": context["commit"],
              "cpu": context["cpu"], "seeds": context["seeds"], "envs": context["envs"],
              "offline_sets": context["offline_sets"], "winner": best.name if best else None,
              "changes": lines_changed, "model_card": sentence, "errors": context.get("errors", []),
              "candidates": [{**asdict(candidates[s.name]), **asdict(s),
                              "offline": context["offline"].get(s.name, {})} for s in ranked]}
    out.mkdir(parents=True, exist_ok=True)
    (out / "selection.md").write_text("\n".join(md) + "\n")
    (out / "selection.json").write_text(json.dumps(_clean(record), indent=1) + "\n")
    return record
