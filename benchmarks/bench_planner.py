"""Median A* planning time on random-obstacle grids (128x128 and 256x256).

Run: .venv/bin/python benchmarks/bench_planner.py [--runs 7]
Prints, per grid size: median / max plan() time over runs (random seeds, corner-to-corner
queries on a 30 m map with ~40 rectangular obstacles: the worst case), the expansions, the
costmap build time, and the median of a typical query (random free cells 8-15 m apart).
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from ctramp_navigation.costmap import CostmapConfig, build_costmap
from ctramp_navigation.planner import plan


def random_obstacles(cells: int, rng: np.random.Generator, n_rect: int = 40) -> np.ndarray:
    grid = np.zeros((cells, cells), bool)
    for _ in range(n_rect):
        w, h = rng.integers(cells // 40 + 1, cells // 10 + 2, size=2)
        i, j = rng.integers(0, cells - max(w, h), size=2)
        grid[j:j + h, i:i + w] = True
    # keep the corners free for the queries
    c = cells // 16
    grid[:c, :c] = False
    grid[-c:, -c:] = False
    return grid


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--size-m", type=float, default=30.0)
    args = ap.parse_args()
    for cells in (128, 256):
        res = args.size_m / cells
        t_plan, t_build, t_typical, expansions, found = [], [], [], [], 0
        for seed in range(args.runs):
            rng = np.random.default_rng(seed)
            obstacle = random_obstacles(cells, rng)
            t0 = time.perf_counter()
            cm = build_costmap(obstacle, res, CostmapConfig())
            t1 = time.perf_counter()
            r = plan(cm, (1.0, 1.0), (args.size_m - 1.0, args.size_m - 1.0))
            t2 = time.perf_counter()
            t_build.append(t1 - t0)
            t_plan.append(t2 - t1)
            if r is not None:
                found += 1
                expansions.append(r.expansions)
            # typical navigation query: random free start and goal 8-15 m apart
            free_j, free_i = np.nonzero(~cm.lethal)
            while True:
                a, b = rng.integers(0, free_i.size, size=2)
                sa = cm.cell_to_world(free_i[a], free_j[a])
                sb = cm.cell_to_world(free_i[b], free_j[b])
                if 8.0 <= np.hypot(sa[0] - sb[0], sa[1] - sb[1]) <= 15.0:
                    break
            t3 = time.perf_counter()
            plan(cm, (float(sa[0]), float(sa[1])), (float(sb[0]), float(sb[1])))
            t_typical.append(time.perf_counter() - t3)
        print(f"{cells}x{cells}: plan median {1e3 * statistics.median(t_plan):.1f} ms "
              f"(max {1e3 * max(t_plan):.1f} ms), costmap build median "
              f"{1e3 * statistics.median(t_build):.2f} ms, expansions median "
              f"{statistics.median(expansions) if expansions else 0:.0f}, "
              f"paths found {found}/{args.runs}; typical 8-15 m query median "
              f"{1e3 * statistics.median(t_typical):.1f} ms")


if __name__ == "__main__":
    main()
