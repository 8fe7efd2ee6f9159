"""ctramp-nav-eval: do predicted maps help robots? Goal reaching and team exploration, headless.

    ctramp-nav-eval --envs 30 --workers 2 --out results/navigation            # both experiments
    ctramp-nav-eval --experiment explore --envs 5 --out /tmp/nav               # one experiment
    ctramp-nav-eval --report-only --out results/navigation                     # rewrite the report

Environments are the unseen test seeds seed0, seed0 + 1, ... (>= 1,000,000, never used in
training). Settings: ``default`` (TerrainConfig's obstacle density 0.12) and ``dense``
(--dense-density, goal reaching only). Each finished (experiment, setting, seed[, variant])
unit is appended to <out>/runs.jsonl at once, so an interrupted run keeps its rows and a rerun
skips what is there; the report (report.md, goals.json, explore.json, PNG plots) is written at
the end from every row in runs.jsonl.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from dataclasses import replace
from pathlib import Path

from ctramp_nav_eval.goal_reaching import GoalConfig, run_goal_env
from ctramp_nav_eval.nav_sim import SimSettings
from ctramp_nav_eval.team_exploration import ExploreConfig, run_explore
from ctramp_nav_eval.variants import EXPLORE_VARIANTS, GOAL_VARIANTS
from ctramp_navigation.navigator_params import task_unknown_cost

FIRST_TEST_SEED = 1_000_000


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--experiment", choices=("goals", "explore", "all"), default="all")
    p.add_argument("--envs", type=int, default=30, help="environments per experiment and setting")
    p.add_argument("--seed0", type=int, default=FIRST_TEST_SEED, help="first environment seed (>= 1,000,000)")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("runs/nav_eval"))
    p.add_argument("--model-dir", default="models")
    p.add_argument("--settings", default="default,dense", help="goal-reaching settings: default,dense")
    p.add_argument("--dense-density", type=float, default=0.2, help="obstacle density of the dense setting")
    p.add_argument("--dense-variants", default=",".join(GOAL_VARIANTS),
                   help="goal-reaching variants run in the dense setting (comma list)")
    p.add_argument("--goal-timeout", type=float, default=GoalConfig.goal_timeout_s, help="[s] sim time per goal")
    p.add_argument("--explore-seconds", type=float, default=ExploreConfig.time_limit_s, help="[s] sim time limit")
    p.add_argument("--coverage-goal", type=float, default=ExploreConfig.coverage_goal)
    p.add_argument("--unknown-cost", type=float, default=-1.0,
                   help="the navigator's unknown_cost in every variant (0 = optimistic planning); < 0 = the "
                        "live navigator's task default (TASK_UNKNOWN_COST: waypoints for goals, explore)")
    p.add_argument("--report-only", action="store_true")
    a = p.parse_args(argv)
    if a.seed0 < FIRST_TEST_SEED:
        p.error(f"--seed0 must be >= {FIRST_TEST_SEED} (unseen test environments), got {a.seed0}")
    if a.envs < 1 or a.workers < 1:
        p.error("--envs and --workers must be >= 1")
    return a


def _units(a: argparse.Namespace) -> list[tuple]:
    """(key, kind, seed, setting, variant), seed by seed: goals default, explore, goals dense.

    Seed-major order, so a run cut short still has paired environments in every experiment.
    """
    settings = [s.strip() for s in a.settings.split(",") if s.strip()]
    goals = a.experiment in ("goals", "all")
    units = []
    for s in range(a.seed0, a.seed0 + a.envs):
        if goals and "default" in settings:
            units.append((f"goals/default/{s}", "goals", s, "default", None))
        if a.experiment in ("explore", "all"):
            units += [(f"explore/default/{s}/{v}", "explore", s, "default", v) for v in EXPLORE_VARIANTS]
        if goals and "dense" in settings:
            units.append((f"goals/dense/{s}", "goals", s, "dense", None))
    return units


def _run_unit(args: tuple) -> tuple[str, list[dict], float, str]:
    key, kind, seed, setting, variant, a = args
    t0 = time.perf_counter()
    try:
        density = a.dense_density if setting == "dense" else SimSettings.obstacle_density
        if kind == "goals":
            variants = GOAL_VARIANTS if setting == "default" else tuple(
                v for v in GOAL_VARIANTS if v in a.dense_variants.split(","))
            cfg = GoalConfig(settings=SimSettings(obstacle_density=density,
                                                  unknown_cost=task_unknown_cost("waypoints", a.unknown_cost)),
                             goal_timeout_s=a.goal_timeout,
                             model_dir=a.model_dir, variants=variants)
            rows = run_goal_env(seed, cfg)
        else:
            cfg = ExploreConfig(time_limit_s=a.explore_seconds, coverage_goal=a.coverage_goal, model_dir=a.model_dir)
            cfg = replace(cfg, settings=replace(cfg.settings, obstacle_density=density,
                                                unknown_cost=task_unknown_cost("explore", a.unknown_cost)))
            rows = [run_explore(seed, variant, cfg)]
        for r in rows:
            r["setting"] = setting
        return key, rows, time.perf_counter() - t0, ""
    except Exception as exc:  # one broken environment must not end the experiment
        return key, [], time.perf_counter() - t0, f"{type(exc).__name__}: {exc}"


def _limit_threads() -> None:
    from ctramp_datasets.cli import _limit_threads as limit
    limit()


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    runs = a.out / "runs.jsonl"
    if not a.report_only:
        done = set()
        if runs.exists():
            done = {json.loads(line)["key"] for line in runs.read_text().splitlines() if line.strip()}
        todo = [u + (a,) for u in _units(a) if u[0] not in done]
        from tqdm import tqdm
        with mp.get_context("spawn").Pool(a.workers, initializer=_limit_threads) as pool, \
                runs.open("a") as fh, tqdm(total=len(todo), desc="nav-eval", unit="run") as bar:
            for key, rows, wall, error in pool.imap_unordered(_run_unit, todo):
                fh.write(json.dumps({"key": key, "wall_s": round(wall, 2), "error": error, "rows": rows}) + "\n")
                fh.flush()
                if error:
                    tqdm.write(f"{key}: {error}")
                bar.update(1)
    from ctramp_nav_eval.report import write_report
    write_report(a.out, vars(a))
    return 0


if __name__ == "__main__":
    sys.exit(main())
