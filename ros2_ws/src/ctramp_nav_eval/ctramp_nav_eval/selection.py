"""The rule ctramp-select-default ranks its candidates by: what a prediction does for robots.

Closed-loop score. In each experiment (goal reaching at the default and at the dense obstacle
density, team exploration), a variant's gain is 1 - median(its times) / median(the baseline's
times), the baseline being ``own`` (goals: time to goal) or ``nearest_frontier`` (exploration: time
to the coverage goal), times censored at the limit, over the units (a robot's goal in an
environment; an environment) that the candidate, the baseline and ``map_share`` all have. The
candidate's ratio is its gain / map sharing's gain: the share of what whole shared maps gain that
it recovers (1: as much as map sharing, 0: no better than no prediction, < 0: worse). The score is
the mean of the ratios over the experiments; one where map sharing gains under MIN_REFERENCE_GAIN
(5 %) is left out, the ratio being noise there, and with none left there is no score. Its 95 % CI
is a paired bootstrap over units (the same draws for the candidate, the baseline and map sharing;
draws where map sharing's gain falls under 5 % are left out).

Offline guards, for model candidates on every offline set (means over environments): region
precision >= 0.85, and terrain MAE on the cells both call ground <= that of the nearest fill of the
same cells (the targets of docs/targets.md and docs/ood.md). Failing one disqualifies.

Eligible: a model candidate with a score and no failed guard (with no offline set the guards are
not checked, and the choice is provisional). ``none`` and ``nearest`` candidates are references,
ranked and shown but never chosen: the inference node loads a model. Order: eligible first, then
the score compared at two decimals (1 % of map sharing's gain; higher first), then the mean SPL over
goal rows of both densities, then the name. The winner is the first eligible candidate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from ctramp_nav_eval.variants import Candidate

REFERENCE = "map_share"
EXPERIMENTS = {   # name -> (row experiment, setting, baseline)
    "goals_default": ("goals", "default", "own"),
    "goals_dense": ("goals", "dense", "own"),
    "explore": ("explore", "default", "nearest_frontier"),
}
MIN_REFERENCE_GAIN = 0.05
SCORE_DIGITS = 2
REGION_PRECISION_MIN = 0.85
N_BOOT = 2000


def _unit(r: dict) -> tuple:
    if r["experiment"] == "goals":
        return r["seed"], r.get("robot", "robot1"), r.get("goal_index", 0)
    return (r["seed"],)


def _time(r: dict) -> float:
    if r["experiment"] == "goals":
        return float(r["time_censored_s"])
    t = r["time_to_goal_s"]
    return float(r["time_limit_s"] if t is None else t)


def paired(rows: list[dict], experiment: str, variants: Sequence[str],
           value: Callable[[dict], float] = _time) -> dict[str, np.ndarray]:
    """variant -> values over the units of one experiment (EXPERIMENTS) that every variant has."""
    kind, setting, _ = EXPERIMENTS[experiment]
    by: dict[str, dict] = {v: {} for v in variants}
    for r in rows:
        if r["experiment"] == kind and r.get("setting", "default") == setting and r["variant"] in by:
            by[r["variant"]][_unit(r)] = value(r)
    common = sorted(set.intersection(*(set(d) for d in by.values())))
    return {v: np.asarray([by[v][u] for u in common], np.float64) for v in variants}


@dataclass
class ExperimentScore:
    n: int                      # paired units
    gain: float                 # the candidate's, over the baseline
    gain_ci: tuple[float, float]
    reference_gain: float       # map sharing's, over the baseline
    ratio: float                # gain / reference_gain; NaN when the experiment is left out


@dataclass
class Guards:
    status: str                 # "passed" | "failed" | "not checked" | "not applied"
    failures: list[str] = field(default_factory=list)


@dataclass
class Standing:
    name: str
    learned: bool
    score: float
    score_ci: tuple[float, float]
    experiments: dict[str, ExperimentScore]
    spl_mean: float
    goals_reached: tuple[int, int]
    collisions: int
    guards: Guards
    eligible: bool
    note: str
    rank: int = 0


def _gains(times: np.ndarray, base: np.ndarray) -> np.ndarray:
    """1 - median(times) / median(base) along the last axis (NaN where the baseline's median is 0)."""
    mb = np.median(base, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(mb > 0, 1.0 - np.median(times, axis=-1) / mb, np.nan)


def _ci(draws: np.ndarray) -> tuple[float, float]:
    ok = draws[np.isfinite(draws)]
    if ok.size < max(2, draws.size // 2):
        return math.nan, math.nan
    return float(np.quantile(ok, 0.025)), float(np.quantile(ok, 0.975))


def closed_loop_score(rows: list[dict], name: str, n_boot: int = N_BOOT, seed: int = 0
                      ) -> tuple[float, tuple[float, float], dict[str, ExperimentScore]]:
    """(score, its 95 % CI, per experiment) of one variant, by the module docstring's rule."""
    rng = np.random.default_rng(seed)
    out: dict[str, ExperimentScore] = {}
    draws = []
    for exp, (_, _, base) in EXPERIMENTS.items():
        t = paired(rows, exp, (base, REFERENCE, name))
        n = len(t[base])
        if n == 0:
            continue
        gain, ref = float(_gains(t[name], t[base])), float(_gains(t[REFERENCE], t[base]))
        idx = rng.integers(0, n, (n_boot, n))
        g_draws, r_draws = _gains(t[name][idx], t[base][idx]), _gains(t[REFERENCE][idx], t[base][idx])
        kept = ref >= MIN_REFERENCE_GAIN
        out[exp] = ExperimentScore(n, gain, _ci(g_draws), ref, gain / ref if kept else math.nan)
        if kept:
            with np.errstate(divide="ignore", invalid="ignore"):
                draws.append(np.where(r_draws >= MIN_REFERENCE_GAIN, g_draws / r_draws, np.nan))
    ratios = [e.ratio for e in out.values() if math.isfinite(e.ratio)]
    if not ratios:
        return math.nan, (math.nan, math.nan), out
    return float(np.mean(ratios)), _ci(np.mean(np.stack(draws), axis=0)), out


def offline_guards(learned: bool, per_set: dict[str, dict]) -> Guards:
    """The offline guards of one candidate; per_set: set name -> {metric: {"mean": ...}} with
    region_precision, terrain_mae_both_ground_m and same_cells_terrain_mae_both_ground_m."""
    if not learned:
        return Guards("not applied")
    if not per_set:
        return Guards("not checked")
    failures = []
    for set_name, m in per_set.items():
        rp = m["region_precision"]["mean"]
        mae, ref = m["terrain_mae_both_ground_m"]["mean"], m["same_cells_terrain_mae_both_ground_m"]["mean"]
        if not (math.isfinite(rp) and rp >= REGION_PRECISION_MIN):
            failures.append(f"{set_name}: region precision {rp:.3f} < {REGION_PRECISION_MIN}")
        if not (math.isfinite(mae) and math.isfinite(ref) and mae <= ref):
            failures.append(f"{set_name}: terrain MAE on both-ground cells {mae:.4f} m > the same-cells "
                            f"nearest fill's {ref:.4f} m")
    return Guards("failed" if failures else "passed", failures)


def _goal_rows(rows: list[dict], name: str) -> list[dict]:
    """The candidate's goal rows (both densities) whose goal own and map_share drove too."""
    by: dict[tuple, dict[str, dict]] = {}
    for r in rows:
        if r["experiment"] == "goals" and r["variant"] in (name, "own", REFERENCE):
            by.setdefault((r.get("setting", "default"), _unit(r)), {})[r["variant"]] = r
    return [d[name] for d in by.values() if len(d) == 3]


def standing(rows: list[dict], candidate: Candidate, per_set: dict[str, dict] | None = None,
             n_boot: int = N_BOOT, seed: int = 0) -> Standing:
    """One candidate's numbers, guards and eligibility (its rank is set by rank_candidates)."""
    score, ci, exps = closed_loop_score(rows, candidate.name, n_boot, seed)
    goal_rows = _goal_rows(rows, candidate.name)
    spl = [r["spl"] for r in goal_rows if r.get("spl") is not None]
    mine = [r for r in rows if r["variant"] == candidate.name]
    guards = offline_guards(candidate.learned, per_set or {})
    if not candidate.learned:
        eligible, note = False, "reference: never chosen (the inference node loads a model)"
    elif not math.isfinite(score):
        eligible, note = False, (f"no score: map sharing gained under {100 * MIN_REFERENCE_GAIN:.0f} % in every "
                                 "experiment" if exps else "no score: no paired runs")
    elif guards.status == "failed":
        eligible, note = False, "disqualified: " + "; ".join(guards.failures)
    else:
        eligible = True
        note = "offline guards not checked (no --offline-data): provisional" if guards.status == "not checked" else ""
    return Standing(candidate.name, candidate.learned, score, ci, exps, float(np.mean(spl)) if spl else math.nan,
                    (sum(bool(r["success"]) for r in goal_rows), len(goal_rows)),
                    int(sum(r.get("collisions", 0) for r in mine)), guards, eligible, note)


def _order(s: Standing) -> tuple:
    score = round(s.score, SCORE_DIGITS) if math.isfinite(s.score) else -math.inf
    spl = s.spl_mean if math.isfinite(s.spl_mean) else -math.inf
    return (not s.eligible, -score, -spl, s.name)


def rank_candidates(rows: list[dict], candidates: Sequence[Candidate],
                    offline: dict[str, dict[str, dict]] | None = None,
                    n_boot: int = N_BOOT, seed: int = 0) -> list[Standing]:
    """Every candidate's Standing, best first (the module docstring's order); the winner is the
    first one if it is eligible. offline: candidate name -> offline_guards' per_set."""
    ranked = sorted((standing(rows, c, (offline or {}).get(c.name), n_boot, seed) for c in candidates), key=_order)
    for k, s in enumerate(ranked, 1):
        s.rank = k
    return ranked


def winner(ranked: list[Standing]) -> Standing | None:
    return ranked[0] if ranked and ranked[0].eligible else None
