"""ctramp-nav-eval's units of work: one (experiment, setting, seed[, variant], team setting) each,
their run keys, and the function a worker runs for one (``run_unit``: its rows, never an exception)."""
from __future__ import annotations

import argparse
import hashlib
import time
from dataclasses import replace
from pathlib import Path

from ctramp_nav_eval.goal_reaching import GoalConfig, run_goal_env
from ctramp_nav_eval.nav_sim import SimSettings
from ctramp_nav_eval.team import comm_ranges, setting_suffix
from ctramp_nav_eval.team_exploration import ExploreConfig, run_explore
from ctramp_navigation.navigator_params import task_unknown_cost


def team_units(a: argparse.Namespace, units: list[tuple]) -> list[tuple]:
    """Each unit once per radio setting of its experiment (team.comm_ranges), its key naming the team
    setting (team.setting_suffix: '' for the default one), with (robots, comm_range_m, link_loss) added."""
    loss = a.link_loss or 0.0
    return [(key + setting_suffix(kind, a.robots, r, loss), kind, seed, setting, variant, (a.robots, r, loss))
            for key, kind, seed, setting, variant in units
            for r in comm_ranges(kind, a.robots, a.comm_ranges, a.link_loss)]


def make_units(a: argparse.Namespace) -> list[tuple]:
    """(key, kind, seed, setting, variant, (robots, comm_range_m, link_loss)), seed by seed: goals
    default, explore, goals dense; each once per radio setting (team_units).

    Seed-major order, so a run cut short still has paired environments in every experiment.
    Candidates (a.candidates) drive in every goal unit, whose key then names the set of them by
    digest; each has exploration units of its own, keyed by its name and digest.
    """
    goals = a.experiment in ("goals", "all")
    dense = goals and "dense" in a.settings and any(v in a.dense_variants for v in a.variants)
    cands = a.candidates
    digests = "".join(sorted(c.digest for c in cands))   # the set of them: their order changes no row
    tag = "/candidates-" + hashlib.sha256(digests.encode()).hexdigest()[:8] if cands else ""
    units = []
    for s in range(a.seed0, a.seed0 + a.envs):
        if goals and "default" in a.settings:
            units.append((f"goals/default/{s}{tag}", "goals", s, "default", None))
        if a.experiment in ("explore", "all"):
            units += [(f"explore/default/{s}/{v}", "explore", s, "default", v) for v in a.explore_variants]
            units += [(f"explore/default/{s}/{c.name}-{c.digest}", "explore", s, "default", c.name) for c in cands]
        if dense:
            units.append((f"goals/dense/{s}{tag}", "goals", s, "dense", None))
    return team_units(a, units)


def unit_keys(a: argparse.Namespace) -> list[str]:
    """The run keys of every unit these options make (the rows a report of them should read)."""
    return [u[0] for u in make_units(a)]


def run_unit(args: tuple) -> tuple[str, list[dict], float, str]:
    key, kind, seed, setting, variant, (robots, comm_range_m, link_loss), a = args
    team = dict(robots=robots, comm_range_m=comm_range_m, link_loss=link_loss)
    t0 = time.perf_counter()
    try:
        density = a.dense_density if setting == "dense" else SimSettings.obstacle_density
        if kind == "goals":
            variants = a.variants if setting == "default" else tuple(v for v in a.variants if v in a.dense_variants)
            variants += tuple(c.name for c in a.candidates)
            settings = a.environments.settings_for(seed, SimSettings(
                obstacle_density=density, unknown_cost=task_unknown_cost("waypoints", a.unknown_cost)),
                setting == "dense")
            cfg = GoalConfig(settings=settings, goal_timeout_s=a.goal_timeout,
                             model_dir=a.model_dir, variants=variants, candidates=a.candidates, **team)
            rows = run_goal_env(seed, cfg)
        else:
            cfg = ExploreConfig(time_limit_s=a.explore_seconds, coverage_goal=a.coverage_goal, model_dir=a.model_dir,
                                candidates=a.candidates, **team)
            settings = a.environments.settings_for(seed, replace(
                cfg.settings, obstacle_density=density, unknown_cost=task_unknown_cost("explore", a.unknown_cost)),
                setting == "dense")
            cfg = replace(cfg, settings=settings)
            rows = [run_explore(seed, variant, cfg)]
        world = _world_record(settings)
        for r in rows:
            r["setting"] = setting
            r.update(world)
        return key, rows, time.perf_counter() - t0, ""
    except Exception as exc:  # one broken environment must not end the experiment
        return key, [], time.perf_counter() - t0, f"{type(exc).__name__}: {exc}"


def _world_record(settings: SimSettings) -> dict:
    """What a row records of its world beyond the seed: the terrain file's name or the world draw."""
    if settings.terrain_file:
        return {"terrain_file": Path(settings.terrain_file).name}
    if settings.world_draw is not None:
        return {"world_draw": settings.world_draw.to_json()}
    return {}


