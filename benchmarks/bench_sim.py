"""Headless simulator speed: physics steps/s, ms per LiDAR scan, real-time factor.

    .venv/bin/python benchmarks/bench_sim.py                      # 1, 2, 6 robots, 240 Hz
    .venv/bin/python benchmarks/bench_sim.py --robots 2 --physics-hz 120 --substeps 2 --threads 2
    .venv/bin/python benchmarks/bench_sim.py --robots 2 6 --ray-caster pybullet heightfield horizon
    .venv/bin/python benchmarks/bench_sim.py --robots 6 --ray-caster horizon horizon-numpy --sim-s 3

Each configuration drives every robot in a slow circle for --sim-s seconds of sim time
with a 5,760-ray LiDAR at 10 Hz per robot (scans batched with scan_all), --repeats
times; prints the medians. The ray casters alternate within each repeat (same seed), so a
load that changes during the run weighs on all of them alike. "horizon-numpy" is the horizon
caster on its numpy path (CTRAMP_HORIZON_KERNEL=numpy), "horizon" its compiled one where numba
is installed.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import time
from typing import Iterator

import numpy as np

from ctramp_common.sysinfo import cpu_model
from ctramp_sim.lidar import LidarConfig
from ctramp_sim.terrain import TerrainConfig, generate_terrain
from ctramp_navigation.traversability import largest_traversable_region, sample_points
from ctramp_sim.horizon_raycast import KERNEL_ENV
from ctramp_sim.world import RAY_CASTERS, PhysicsConfig, SimWorld


@contextlib.contextmanager
def _horizon_kernel(numpy_path: bool) -> Iterator[None]:
    """CTRAMP_HORIZON_KERNEL, which HorizonRayCaster reads when it is made: numpy or compiled."""
    saved = os.environ.pop(KERNEL_ENV, None)
    if numpy_path:
        os.environ[KERNEL_ENV] = "numpy"
    try:
        yield
    finally:
        os.environ.pop(KERNEL_ENV, None)
        if saved is not None:
            os.environ[KERNEL_ENV] = saved


def run_once(n_robots: int, sim_s: float, physics: PhysicsConfig, lidar: LidarConfig, seed: int,
             ray_caster: str = "pybullet") -> dict:
    terrain = generate_terrain(TerrainConfig(), seed)
    region = largest_traversable_region(terrain)
    xy = sample_points(region, n_robots, 3.0, np.random.default_rng(seed), terrain.resolution_m)
    starts = [(x, y, 0.0) for x, y in xy]
    with _horizon_kernel(ray_caster == "horizon-numpy"):
        world = SimWorld(terrain, starts, lidar, physics=physics, ray_caster=ray_caster.removesuffix("-numpy"))
    with world:
        for k in range(n_robots):
            world.set_cmd_vel(k, 0.5, 0.3)
        physics_s = scan_s = scan_cpu_s = physics_cpu_s = 0.0
        scans = steps = 0
        next_scan = 0.0
        t_start = time.perf_counter()
        while world.sim_time_s < sim_s:
            if world.sim_time_s >= next_scan - 1e-9:
                t0, c0 = time.perf_counter(), time.process_time()
                world.scan_all()
                scan_s += time.perf_counter() - t0
                scan_cpu_s += time.process_time() - c0
                scans += 1
                next_scan += lidar.period_s
            t0, c0 = time.perf_counter(), time.process_time()
            world.step()
            physics_s += time.perf_counter() - t0
            physics_cpu_s += time.process_time() - c0
            steps += 1
        wall = time.perf_counter() - t_start
    return {"steps_per_s": steps / physics_s, "ms_per_scan": 1000 * scan_s / (scans * n_robots),
            "cpu_ms_per_scan": 1000 * scan_cpu_s / (scans * n_robots),
            "cpu_s_per_sim_s": (scan_cpu_s + physics_cpu_s) / sim_s, "rtf": sim_s / wall}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", type=int, nargs="+", default=[1, 2, 6])
    ap.add_argument("--sim-s", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--physics-hz", type=float, default=240.0)
    ap.add_argument("--substeps", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2, help="rayTestBatch threads")
    ap.add_argument("--horizontal-steps", type=int, default=360)
    ap.add_argument("--ray-caster", nargs="+", default=["pybullet"], choices=[*RAY_CASTERS, "horizon-numpy"])
    args = ap.parse_args(argv)
    physics = PhysicsConfig(physics_hz=args.physics_hz, substeps=args.substeps)
    lidar = LidarConfig(horizontal_steps=args.horizontal_steps, num_threads=args.threads)
    print(f"physics {args.physics_hz} Hz x{args.substeps} substeps, {lidar.num_rays} rays at {lidar.rate_hz} Hz, "
          f"threads {args.threads}, {args.sim_s} sim s, median of {args.repeats}")
    print(f"CPU: {cpu_model()}; load average {os.getloadavg()[0]:.1f} (CPU ms are process CPU time, "
          "all threads: less skewed by a busy machine than wall ms)")
    for n in args.robots:
        runs: dict[str, list[dict]] = {caster: [] for caster in args.ray_caster}
        for seed in range(args.repeats):
            for caster in args.ray_caster:
                runs[caster].append(run_once(n, args.sim_s, physics, lidar, seed, caster))
        for caster, rs in runs.items():
            med = {key: statistics.median(r[key] for r in rs) for key in rs[0]}
            print(f"{caster:11s} robots {n}: steps/s {med['steps_per_s']:.0f}  ms/scan {med['ms_per_scan']:.1f}  "
                  f"CPU ms/scan {med['cpu_ms_per_scan']:.1f}  CPU-s per sim-s {med['cpu_s_per_sim_s']:.2f}  "
                  f"RTF {med['rtf']:.2f}")
        print(f"  load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
