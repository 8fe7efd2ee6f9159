"""ctramp-nav-eval's options: the parser, and the checks that exit 2 naming what is wrong
(variant names, unseen seeds, team and radio settings, terrain files and world configs)."""
from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path

from ctramp_nav_eval.environments import EnvironmentSource
from ctramp_nav_eval.goal_reaching import GoalConfig
from ctramp_nav_eval.peer_radio import DEFAULT_COMM_RANGE_M
from ctramp_nav_eval.team import MAX_ROBOTS, MIN_ROBOTS
from ctramp_nav_eval.team_exploration import ExploreConfig
from ctramp_nav_eval.variants import EXPLORE_VARIANTS, GOAL_VARIANTS

FIRST_TEST_SEED = 1_000_000
SETTINGS = ("default", "dense")
EPILOG = """examples:
  ctramp-nav-eval --envs 30 --workers 2 --out results/navigation
  ctramp-nav-eval --experiment goals --variants own,default,map_share --settings default --envs 10 --out runs/nav
  ctramp-nav-eval --experiment explore --explore-variants nearest_frontier,predicted --envs 10 --out runs/nav_ex
  ctramp-nav-eval --world-config ros2_ws/src/ctramp_sim/config/worlds/test_terraces.yaml --envs 30 --out runs/nav_terraces
  ctramp-nav-eval --terrain-dir data/survey_tiles --envs 12 --out runs/nav_survey   # environment k on the k-th file
  ctramp-nav-eval --envs 30 --ray local --workers 2 --out runs/nav                  # Ray on this machine
  ctramp-nav-eval --envs 300 --ray HEAD:6379 --out /shared/nav_eval                 # on a Ray cluster
  ctramp-nav-eval --robots 3 --comm-range 5,10,20 --link-loss 0.2 --envs 10 --out runs/nav_team3

Rows go to <out>/runs.jsonl as units finish; a rerun skips the units there. Docs:
ros2_ws/src/ctramp_nav_eval/README.md, docs/scaling.md (Ray)."""


def _names(p: argparse.ArgumentParser, option: str, text: str, known: tuple[str, ...]) -> tuple[str, ...]:
    """A comma list of names, each one of known (exit 2 listing them), in known's order."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        p.error(f"{option}: unknown {', '.join(map(repr, unknown)) or 'empty list'}; known: {', '.join(known)}")
    return tuple(k for k in known if k in names)


def _environment_source(p: argparse.ArgumentParser, a: argparse.Namespace) -> EnvironmentSource:
    """The worlds of --terrain-dir / --world-config, every input checked now (exit 2 naming a bad one)."""
    try:
        if a.terrain_dir is not None and not a.report_only:
            return EnvironmentSource.from_terrain_dir(a.terrain_dir, a.seed0, a.envs)
        if a.world_config is not None and not a.report_only:
            return EnvironmentSource.from_world_config(a.world_config, a.seed0)
    except (OSError, ValueError) as exc:
        p.error(str(exc))
    return EnvironmentSource(a.seed0)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ctramp-nav-eval", description=__doc__.split("\n\n")[0], epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--experiment", choices=("goals", "explore", "all"), default="all")
    p.add_argument("--envs", type=int, default=30, help="environments per experiment and setting")
    p.add_argument("--seed0", type=int, default=FIRST_TEST_SEED, help="first environment seed (>= 1,000,000)")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("runs/nav_eval"))
    p.add_argument("--model-dir", default="models")
    p.add_argument("--settings", default=None,
                   help="goal-reaching settings: default,dense (with --terrain-dir: default)")
    p.add_argument("--dense-density", type=float, default=0.2, help="obstacle density of the dense setting")
    p.add_argument("--variants", default=",".join(GOAL_VARIANTS),
                   help=f"goal-reaching variants (comma list of {', '.join(GOAL_VARIANTS)})")
    p.add_argument("--dense-variants", default=",".join(GOAL_VARIANTS),
                   help="of --variants, those run in the dense setting (comma list)")
    p.add_argument("--explore-variants", default=",".join(EXPLORE_VARIANTS),
                   help=f"team-exploration variants (comma list of {', '.join(EXPLORE_VARIANTS)})")
    worlds = p.add_mutually_exclusive_group()
    worlds.add_argument("--terrain-dir", type=Path, default=None, metavar="DIR",
                        help="run on terrain files (.npy / 16-bit .png, each with its .json sidecar, as the sim's "
                             "terrain_file): environment k on the k-th file in sorted order; --envs at most "
                             "the number of files")
    worlds.add_argument("--world-config", type=Path, default=None, metavar="FILE.yaml",
                        help="draw each environment's world from this randomisation spec (ctramp_sim/world_draw.py, "
                             "as ctramp-generate-dataset --world-config): terrain family, relief, obstacles, "
                             "LiDAR, speed; e.g. ros2_ws/src/ctramp_sim/config/worlds/test_terraces.yaml")
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="run the units as Ray tasks: 'local' (the default: a private instance with --workers "
                        "CPUs), 'auto' (the cluster this machine joined) or HOST:PORT / ray://HOST:PORT; needs "
                        "requirements-ray.txt; this command writes --out, every node reads --model-dir and "
                        "--terrain-dir at the same paths")
    p.add_argument("--goal-timeout", type=float, default=GoalConfig.goal_timeout_s, help="[s] sim time per goal")
    p.add_argument("--explore-seconds", type=float, default=ExploreConfig.time_limit_s, help="[s] sim time limit")
    p.add_argument("--coverage-goal", type=float, default=ExploreConfig.coverage_goal)
    p.add_argument("--robots", type=int, default=MIN_ROBOTS,
                   help=f"robots per team, {MIN_ROBOTS}..{MAX_ROBOTS}, in both experiments")
    p.add_argument("--comm-range", default=None, metavar="M[,M...]",
                   help="[m] the radio's range (the relay's comm_range_m), one setting per value of a comma "
                        f"list (e.g. 5,10,20); default {DEFAULT_COMM_RANGE_M:g} m, except goal reaching with 2 "
                        "robots and no --link-loss, where robot 1 hears robot 2's whole trajectory")
    p.add_argument("--link-loss", type=float, default=None, metavar="P",
                   help="probability in [0, 1] that a radio message is lost (the relay's drop_probability; "
                        "trajectory points are resent, a lost map waits for the next share); default 0")
    p.add_argument("--unknown-cost", type=float, default=-1.0,
                   help="the navigator's unknown_cost in every variant (0 = optimistic planning); < 0 = the "
                        "live navigator's task default (TASK_UNKNOWN_COST: waypoints for goals, explore)")
    p.add_argument("--report-only", action="store_true")
    return p


def unseen_seeds_problem(seed0: int, envs: int) -> str:
    """'' when the environments are unseen test seeds, else why not (ctramp-nav-eval's rule)."""
    return "" if seed0 >= FIRST_TEST_SEED else \
        f"--seed0 must be >= {FIRST_TEST_SEED} (unseen test environments), got {seed0}"


def parse_args(argv: list[str] | None,
               seeds_problem: Callable[[int, int], str] = unseen_seeds_problem) -> argparse.Namespace:
    """The options, checked: names, seeds (seeds_problem(seed0, envs): '' or why they may not be
    used), and every terrain file or world config (exit 2 naming what is wrong). a.candidates = ()."""
    p = build_parser()
    a = p.parse_args(argv)
    if problem := seeds_problem(a.seed0, a.envs):
        p.error(problem)
    if a.envs < 1 or a.workers < 1:
        p.error("--envs and --workers must be >= 1")
    a.settings = _names(p, "--settings", a.settings or ("default" if a.terrain_dir else ",".join(SETTINGS)),
                        SETTINGS)
    if a.terrain_dir is not None and "dense" in a.settings:
        p.error("--settings dense raises the generated obstacle density; a terrain file's obstacles are its "
                "own: use --settings default with --terrain-dir")
    a.variants = _names(p, "--variants", a.variants, GOAL_VARIANTS)
    a.dense_variants = _names(p, "--dense-variants", a.dense_variants, GOAL_VARIANTS)
    a.explore_variants = _names(p, "--explore-variants", a.explore_variants, EXPLORE_VARIANTS)
    _check_team_options(p, a)
    a.environments = _environment_source(p, a)
    if a.ray is not None:   # Ray workers may start in another directory
        a.model_dir = str(Path(a.model_dir).resolve())
    a.candidates = ()
    return a


def _check_team_options(p: argparse.ArgumentParser, a: argparse.Namespace) -> None:
    """--robots, --comm-range (parsed into a.comm_ranges) and --link-loss in range, or exit 2 naming them."""
    if not MIN_ROBOTS <= a.robots <= MAX_ROBOTS:
        p.error(f"--robots must be {MIN_ROBOTS}..{MAX_ROBOTS}, got {a.robots}")
    a.comm_ranges = None
    if a.comm_range is not None:
        try:
            ranges = [float(v) for v in a.comm_range.split(",") if v.strip()]
        except ValueError:
            p.error(f"--comm-range must be metres (a comma list of numbers > 0), got {a.comm_range!r}")
        bad = [v for v in ranges if not (math.isfinite(v) and v > 0.0)]
        if bad or not ranges:
            p.error(f"--comm-range values must be finite and > 0 m, got {a.comm_range!r}")
        a.comm_ranges = list(dict.fromkeys(ranges))
    if a.link_loss is not None and not (math.isfinite(a.link_loss) and 0.0 <= a.link_loss <= 1.0):
        p.error(f"--link-loss must be in [0, 1], got {a.link_loss}")


