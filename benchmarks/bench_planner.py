"""Median A* planning time on random-obstacle grids (128x128 and 256x256).

Run: .venv/bin/python benchmarks/bench_planner.py [--runs 7] [--loop compiled python]
Prints, per grid size and A* loop (the numba-compiled one and the Python one, alternated run by
run, so both see the same load): median / max plan() time over runs (random seeds, corner-to-corner
queries on a 30 m map with ~40 rectangular obstacles: the worst case), the expansions, the
costmap build time, and the median of a typical query (random free cells 8-15 m apart).
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from ctramp_navigation.costmap import CostmapConfig, build_costmap
from ctramp_navigation import planner_kernels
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
    ap.add_argument("--loop", nargs="+", choices=("compiled", "python"), default=["compiled", "python"])
    args = ap.parse_args()
    if "compiled" in args.loop and not planner_kernels.COMPILED:
        raise SystemExit("numba is not installed: only --loop python can run")
    planner_kernels.warm_up()
    compiled_default = planner_kernels.COMPILED
    for cells in (128, 256):
        res = args.size_m / cells
        stats = {loop: {"plan": [], "build": [], "typical": [], "exp": [], "found": 0} for loop in args.loop}
        for seed in range(args.runs):
            for loop in args.loop:
                planner_kernels.COMPILED = loop == "compiled"
                st = stats[loop]
                rng = np.random.default_rng(seed)
                obstacle = random_obstacles(cells, rng)
                t0 = time.perf_counter()
                cm = build_costmap(obstacle, res, CostmapConfig())
                t1 = time.perf_counter()
                r = plan(cm, (1.0, 1.0), (args.size_m - 1.0, args.size_m - 1.0))
                t2 = time.perf_counter()
                st["build"].append(t1 - t0)
                st["plan"].append(t2 - t1)
                if r is not None:
                    st["found"] += 1
                    st["exp"].append(r.expansions)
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
                st["typical"].append(time.perf_counter() - t3)
        planner_kernels.COMPILED = compiled_default
        for loop, st in stats.items():
            print(f"{cells}x{cells} {loop:8s}: plan median {1e3 * statistics.median(st['plan']):.1f} ms "
                  f"(max {1e3 * max(st['plan']):.1f} ms), costmap build median "
                  f"{1e3 * statistics.median(st['build']):.2f} ms, expansions median "
                  f"{statistics.median(st['exp']) if st['exp'] else 0:.0f}, "
                  f"paths found {st['found']}/{args.runs}; typical 8-15 m query median "
                  f"{1e3 * statistics.median(st['typical']):.1f} ms")


if __name__ == "__main__":
    main()
