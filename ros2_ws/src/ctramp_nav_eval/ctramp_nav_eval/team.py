"""Team sizes and placing a team in an environment's free space (the largest traversable region).

Both experiments run teams of ``MIN_ROBOTS``..``MAX_ROBOTS``. A team that does not fit (the region
is too small, or sequential random placement cannot keep the robots apart) raises
``TeamPlacementError``, whose message names the world seed, the team size and the free area, so
the CLI can say why it stops instead of reporting an unrelated failure.
"""
from __future__ import annotations

import numpy as np

from ctramp_navigation.traversability import sample_points
from ctramp_nav_eval.peer_radio import DEFAULT_COMM_RANGE_M

MIN_ROBOTS, MAX_ROBOTS = 2, 4
MIN_REGION_CELLS = 100   # a smaller region has no room for routes or goals


class TeamPlacementError(ValueError):
    """The team does not fit the environment's free space."""


def check_team_size(robots: int) -> int:
    if not MIN_ROBOTS <= int(robots) <= MAX_ROBOTS:
        raise ValueError(f"robots must be {MIN_ROBOTS}..{MAX_ROBOTS}, got {robots}")
    return int(robots)


def free_area_m2(region: np.ndarray, resolution_m: float) -> float:
    return float(region.sum()) * resolution_m ** 2


def _placement_error(seed: int, robots: int, region: np.ndarray, res: float, why: str) -> TeamPlacementError:
    return TeamPlacementError(f"cannot place a team of {robots} robots in world seed {seed}: {why} "
                              f"(free area {free_area_m2(region, res):.1f} m^2, {int(region.sum())} cells)")


def place_apart(region: np.ndarray, robots: int, min_sep_m: float, rng: np.random.Generator,
                resolution_m: float, seed: int) -> np.ndarray:
    """(robots, 2) start positions in the region, pairwise >= min_sep_m apart (sample_points)."""
    if region.sum() <= MIN_REGION_CELLS:
        raise _placement_error(seed, robots, region, resolution_m, "the traversable region is too small")
    try:
        return sample_points(region, robots, min_sep_m, rng, resolution_m)
    except ValueError as exc:
        raise _placement_error(seed, robots, region, resolution_m, f"no {min_sep_m:g} m spacing fits ({exc})") from exc


def team_starts(region: np.ndarray, res: float, rng: np.random.Generator, spread_m: tuple[float, float],
                robots: int, seed: int, min_sep_m: float = 1.0) -> np.ndarray:
    """(robots, 3) x, y, yaw of a team that starts together (a common base).

    Robot 1 anywhere in the region; every other robot in the region ``spread_m`` from robot 1 and
    at least ``min_sep_m`` from the robots already placed. Where no such cell is left, a point of
    one sample_points draw of the whole team (2 m apart) is used instead."""
    if region.sum() == 0:
        raise _placement_error(seed, robots, region, res, "the traversable region is empty")
    first = sample_points(region, 1, 0.0, rng, res)[0]
    jj, ii = np.nonzero(region)
    xy = np.column_stack([(ii + 0.5) * res, (jj + 0.5) * res])
    d = np.hypot(xy[:, 0] - first[0], xy[:, 1] - first[1])
    in_spread = (d >= spread_m[0]) & (d <= spread_m[1])
    placed, fallback = [first], None
    for k in range(1, robots):
        free = in_spread.copy()
        for q in placed[1:]:
            free &= np.hypot(xy[:, 0] - q[0], xy[:, 1] - q[1]) >= min_sep_m
        ok = np.nonzero(free)[0]
        if len(ok):
            placed.append(xy[rng.choice(ok)])
            continue
        if fallback is None:
            try:
                fallback = sample_points(region, robots, 2.0, rng, res)
            except ValueError as exc:
                raise _placement_error(seed, robots, region, res, f"no 2 m spacing fits ({exc})") from exc
        placed.append(fallback[k])
    yaw = rng.uniform(-np.pi, np.pi, robots)
    return np.array([[p[0], p[1], a] for p, a in zip(placed, yaw)])


def comm_ranges(experiment: str, robots: int, comm_range_m: list[float] | None,
                link_loss: float | None) -> list[float | None]:
    """The radio ranges one experiment runs (one setting each).

    --comm-range's values when given. Otherwise exploration runs the relay's default range, and
    goal reaching runs None (robot 1 hears robot 2's whole trajectory, the experiment as it always
    was) with two robots and no --link-loss, else the default range."""
    if comm_range_m:
        return list(comm_range_m)
    if experiment == "goals" and robots == 2 and link_loss is None:
        return [None]
    return [DEFAULT_COMM_RANGE_M]


def setting_suffix(experiment: str, robots: int, comm_range_m: float | None, link_loss: float) -> str:
    """The part of a run key (runs.jsonl) naming a team setting; '' for the default one, so the
    keys of runs made before teams and radio settings existed stay what they were."""
    default_range = None if experiment == "goals" else DEFAULT_COMM_RANGE_M
    parts = []
    if robots != MIN_ROBOTS:
        parts.append(f"robots{robots}")
    if comm_range_m != default_range:
        parts.append(f"range{comm_range_m:g}")
    if link_loss:
        parts.append(f"loss{link_loss:g}")
    return "".join(f"/{p}" for p in parts)
