"""Build a pool of test maps for the retrieval page in well under a minute (no sim, no rclpy).

    ctramp-viewer-pool --out data/viewer_pool [--maps 1000] [--maps-per-env 2] [--seed 1000000]

Each environment is the simulator's own terrain (ctramp_sim.terrain.generate_terrain, the same
diamond-square ground and obstacle fields the sim loads, seeds from 1,000,000 up: the test
range training never saw). In it a robot drives a smooth random walk through the largest
free region, kept ``robot_radius_m`` off obstacles; its partial heightmap is what a 2.5-D
range sensor of ``sensor_range_m`` sees from every 1.5 m of the walk, obstacles casting
shadows (a cell behind an obstacle cell, seen from the sensor, stays unknown). That stands in
for the dense core of a LiDAR elevation map of a real run (6 m; the sparse far rings of a
real scan are left out: on 300-map pools CTrAMP found a walk's own map at rank 1 for 16-22 %
of walks at 5-7 m, 2-7 % at 10-14 m); pools built from simulator bags
(ctramp-build-dataset) load the same way, so `--data` can point at either.

Output: the dataset shard format of docs/dataset_format.md, split ``test`` only:
manifest.json + pairs_test_0000.npz (traj, traj_len, height, env_seed, rotation,
is_subtrajectory) with ``generator_version`` "viewer-pool-1".
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from ctramp_sim.terrain import TerrainConfig, generate_terrain

GENERATOR_VERSION = "viewer-pool-1"
STEP_M = 0.3


def free_region(obstacle: np.ndarray, resolution_m: float, robot_radius_m: float) -> np.ndarray:
    """The largest 8-connected region of cells at least robot_radius_m from any obstacle or the edge."""
    free = (~obstacle).astype(np.uint8)
    free[[0, -1], :] = 0
    free[:, [0, -1]] = 0
    dist = cv2.distanceTransform(free, cv2.DIST_L2, 5) * resolution_m
    safe = (dist > robot_radius_m).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(safe, connectivity=8)
    if n <= 1:
        return np.zeros_like(obstacle, bool)
    biggest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == biggest


def random_walk(rng: np.random.Generator, region: np.ndarray, resolution_m: float, n_steps: int,
                step_m: float = STEP_M) -> np.ndarray:
    """(n, 2) x, y [m]: a heading-persistent walk that turns away from cells outside region."""
    cells = np.argwhere(region)
    j, i = cells[rng.integers(len(cells))]
    p = (np.array([i, j], np.float64) + 0.5) * resolution_m
    ny, nx = region.shape

    def inside(q: np.ndarray) -> bool:
        ci, cj = int(q[0] / resolution_m), int(q[1] / resolution_m)
        return 0 <= ci < nx and 0 <= cj < ny and bool(region[cj, ci])

    heading = rng.uniform(0.0, 2.0 * np.pi)
    pts = [p.copy()]
    for _ in range(n_steps - 1):
        heading += rng.normal(0.0, 0.15)
        for attempt in range(12):
            q = p + step_m * np.array([np.cos(heading), np.sin(heading)])
            if inside(q):
                break
            heading += rng.choice((-1.0, 1.0)) * rng.uniform(0.4, 1.2) * (1 + attempt // 4)
        else:
            continue
        p = q
        pts.append(p.copy())
    return np.asarray(pts, np.float32)


def visible_cells(obstacle: np.ndarray, traj: np.ndarray, resolution_m: float, sensor_range_m: float,
                  every_m: float = 1.5) -> np.ndarray:
    """Cells a range sensor sees from points every_m along traj, obstacle cells casting shadows."""
    ny, nx = obstacle.shape
    radius_px = sensor_range_m / resolution_m
    polar_size = (int(np.ceil(radius_px)), 180)  # (radius bins, 2-degree angle bins): warpPolar dsize
    occ = obstacle.astype(np.uint8) * 255
    yy, xx = np.mgrid[0:ny, 0:nx]
    seen = np.zeros((ny, nx), bool)
    stride = max(1, int(round(every_m / STEP_M)))
    for x, y in traj[::stride]:
        cx, cy = x / resolution_m - 0.5, y / resolution_m - 0.5
        polar = cv2.warpPolar(occ, polar_size, (cx, cy), radius_px, cv2.WARP_POLAR_LINEAR)
        blocked = np.maximum.accumulate(polar > 127, axis=1)
        shadow = np.zeros_like(blocked)
        shadow[:, 1:] = blocked[:, :-1]  # an obstacle's own near face is seen
        shadow_xy = cv2.warpPolar(shadow.astype(np.uint8) * 255, (nx, ny), (cx, cy), radius_px,
                                  cv2.WARP_POLAR_LINEAR | cv2.WARP_INVERSE_MAP)
        in_range = (xx - cx) ** 2 + (yy - cy) ** 2 <= radius_px ** 2
        seen |= in_range & (shadow_xy < 128)
    return seen


def build_pool(out_dir: str | Path, n_maps: int = 1000, maps_per_env: int = 2, cells: int = 128,
               size_m: float = 30.0, seed: int = 1_000_000, sensor_range_m: float = 6.0,
               min_steps: int = 120, max_steps: int = 400, robot_radius_m: float = 0.4) -> dict:
    """Write the pool to out_dir and return its manifest."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = TerrainConfig(size_m=size_m, cells=cells)
    res = cfg.resolution_m
    heights, trajs, env_seeds = [], [], []
    env_seed = seed
    while len(heights) < n_maps:
        terrain = generate_terrain(cfg, seed=env_seed)
        region = free_region(terrain.obstacle_mask, res, robot_radius_m)
        rng = np.random.default_rng(env_seed)
        if region.sum() * res * res >= 50.0:  # skip the rare world with no room to drive
            for _ in range(min(maps_per_env, n_maps - len(heights))):
                traj = random_walk(rng, region, res, int(rng.integers(min_steps, max_steps + 1)))
                seen = visible_cells(terrain.obstacle_mask, traj, res, sensor_range_m)
                heights.append(np.where(seen, terrain.heights, np.nan).astype(np.float16))
                trajs.append(traj)
                env_seeds.append(env_seed)
        env_seed += 1
    length = max(len(t) for t in trajs)
    traj_arr = np.full((len(trajs), length, 2), np.nan, np.float32)
    for k, t in enumerate(trajs):
        traj_arr[k, :len(t)] = t
    np.savez(out_dir / "pairs_test_0000.npz", traj=traj_arr,
             traj_len=np.array([len(t) for t in trajs], np.int32), height=np.stack(heights),
             env_seed=np.array(env_seeds, np.int64), rotation=np.zeros(len(trajs), np.int8),
             is_subtrajectory=np.zeros(len(trajs), bool))
    seeds = sorted(set(env_seeds))
    manifest = {"format_version": 1, "generator_version": GENERATOR_VERSION, "map_cells": cells,
                "size_m": size_m, "resolution_m": res, "rotations": [0], "masking": False, "synthetic": True,
                "sensor_range_m": sensor_range_m,
                "splits": {"test": {"seeds": seeds, "triplet_shards": [], "pair_shards": ["pairs_test_0000.npz"],
                                    "n_triplets": 0, "n_pairs": len(trajs)}}}
    (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="ctramp-viewer-pool", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, required=True, help="output directory (dataset shard format)")
    ap.add_argument("--maps", type=int, default=1000, help="maps in the pool (default 1000)")
    ap.add_argument("--maps-per-env", type=int, default=2, help="robots (maps) per environment")
    ap.add_argument("--cells", type=int, default=128, help="cells per map edge (the model's 128)")
    ap.add_argument("--seed", type=int, default=1_000_000, help="first environment seed")
    ap.add_argument("--sensor-range", type=float, default=6.0,
                    help="range of the dense part of a LiDAR elevation map [m] (default 6)")
    args = ap.parse_args(argv)
    if args.maps < 1 or args.maps_per_env < 1 or args.cells < 16:
        ap.error("--maps and --maps-per-env must be >= 1, --cells >= 16")
    t0 = time.monotonic()
    manifest = build_pool(args.out, args.maps, args.maps_per_env, args.cells, seed=args.seed,
                          sensor_range_m=args.sensor_range)
    info = manifest["splits"]["test"]
    print(f"wrote {info['n_pairs']} maps from {len(info['seeds'])} environments to {args.out} "
          f"in {time.monotonic() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
