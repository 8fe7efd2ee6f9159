"""Speed of ctramp_mapping's core: scan fusion and publish-ready layers.

    .venv/bin/python benchmarks/bench_mapping.py            # medians over 200 runs
    .venv/bin/python benchmarks/bench_mapping.py --runs 50
    .venv/bin/python benchmarks/bench_mapping.py --rolling  # + fusion into a rolling map, side by side

Scan: 5,760 points (16 rings x 360, like a VLP-16) cast onto a gently rolling plane with a few
boxes, from a sensor moving across the map, so every run fuses into an already-populated map.
Rolling (--rolling): the same scans into a robot-centric map (ElevationMapConfig.rolling) from a
sensor driving on in a straight line at 0.1 m per scan (1 m/s at 10 Hz), so the map re-centres
every ~30 scans; printed with the median, the mean (the shifts are amortised into it) and the
median of the scans that shifted the map, beside the same scans from the same map-relative poses
fused into a fixed map (the same points land in the map, so the difference is what rolling adds).
Layers: elevation -> /map heightmap encoding, obstacle layer (local-ground min filter), and the
HeightMap + two OccupancyGrid messages (building only; serialisation happens in rclpy publish).
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from ctramp_mapping.elevation_map import ElevationMap, ElevationMapConfig
from ctramp_mapping.layers import height_occupancy, obstacle_grid
from ctramp_common.transforms import quat_to_rotation, yaw_to_quat


def synthetic_scan(rng: np.random.Generator, sensor_z_m: float = 0.42, n_rings: int = 16,
                   n_az: int = 360) -> np.ndarray:
    """(n_rings * n_az, 3) sensor-frame points of a VLP-16-like scan over a plane with noise."""
    elev = np.deg2rad(np.linspace(-15, 15, n_rings))[:, None]
    az = np.deg2rad(np.arange(n_az) * 360.0 / n_az)[None, :]
    rng_m = np.where(elev < -1e-3, sensor_z_m / np.tan(-np.minimum(elev, -1e-3)), 8.0)
    rng_m = np.minimum(rng_m, 12.0) + rng.normal(0, 0.02, (n_rings, n_az))
    d = np.stack([np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.sin(elev) + 0 * az], -1)
    return (d * rng_m[..., None]).reshape(-1, 3).astype(np.float32)


def median_ms(fn, runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def bench_fuse(cells: int, size_m: float, runs: int) -> float:
    rng = np.random.default_rng(0)
    emap = ElevationMap(ElevationMapConfig(size_m=size_m, cells=cells))
    scans = [synthetic_scan(rng) for _ in range(8)]
    state = {"k": 0}

    def one() -> None:
        k = state["k"]
        state["k"] += 1
        x = 5.0 + (k % 200) * 0.1
        r = quat_to_rotation(yaw_to_quat(0.01 * k))
        emap.fuse(scans[k % len(scans)], r, np.array([x, size_m / 2, 0.42]), float(k) * 0.1)

    for _ in range(10):
        one()
    return median_ms(one, runs)


def bench_fuse_rolling(cells: int, size_m: float, runs: int) -> tuple[float, float, float, int, float, float]:
    """(median, mean, median of the shifting scans) [ms], the number of shifts, and the (median,
    mean) [ms] of the same scans from the same map-relative poses into a fixed map."""
    rng = np.random.default_rng(0)
    emap = ElevationMap(ElevationMapConfig(size_m=size_m, cells=cells, rolling=True))
    fixed = ElevationMap(ElevationMapConfig(size_m=size_m, cells=cells))
    scans = [synthetic_scan(rng) for _ in range(8)]
    times, shift_times, fixed_times = [], [], []
    for k in range(10 + runs):
        r = quat_to_rotation(yaw_to_quat(0.01 * k))
        t = np.array([size_m / 2 + k * 0.1, size_m / 2, 0.42])
        t0 = time.perf_counter()
        stats = emap.fuse(scans[k % len(scans)], r, t, k * 0.1)
        t1 = time.perf_counter()
        fixed.fuse(scans[k % len(scans)], r, t - (*emap.origin_xy_m, 0.0), k * 0.1)
        t2 = time.perf_counter()
        if k >= 10:
            times.append((t1 - t0) * 1e3)
            fixed_times.append((t2 - t1) * 1e3)
            if stats.shift_ij != (0, 0):
                shift_times.append(times[-1])
    return (statistics.median(times), statistics.fmean(times),
            statistics.median(shift_times) if shift_times else float("nan"), len(shift_times),
            statistics.median(fixed_times), statistics.fmean(fixed_times))


def bench_layers(cells: int, size_m: float, runs: int) -> float:
    from ctramp_common.conversions import heightmap_to_msg, occupancy_grid_msg

    rng = np.random.default_rng(1)
    res = size_m / cells
    elev = (0.3 * rng.random((cells, cells))).astype(np.float32)
    elev[rng.random((cells, cells)) < 0.05] += 0.7
    elev[rng.random((cells, cells)) < 0.4] = np.nan
    var = np.full_like(elev, 1e-3)

    def one() -> None:
        heightmap_to_msg(elev, res, 1.0, variance=var)
        occupancy_grid_msg(height_occupancy(elev), res, 1.0)
        occupancy_grid_msg(obstacle_grid(elev, res), res, 1.0)

    return median_ms(one, runs)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--rolling", action="store_true", help="also fuse into a rolling (robot-centric) map")
    args = parser.parse_args(argv)
    for cells, size_m in ((128, 15.0), (256, 30.0)):
        print(f"fuse 5760-point scan into {cells}x{cells}: median {bench_fuse(cells, size_m, args.runs):.3f} ms")
        if args.rolling:
            med, mean, shifting, n, fixed, fixed_mean = bench_fuse_rolling(cells, size_m, args.runs)
            print(f"fuse 5760-point scan into {cells}x{cells} rolling: median {med:.3f} ms, mean {mean:.3f} ms, "
                  f"{n} shifts: median {shifting:.3f} ms; same poses into a fixed map: median {fixed:.3f} ms, "
                  f"mean {fixed_mean:.3f} ms (rolling adds {med - fixed:+.3f} ms median, "
                  f"{mean - fixed_mean:+.3f} ms mean)")
    for cells, size_m in ((128, 15.0), (256, 30.0)):
        print(f"layers + 3 messages {cells}x{cells}: median {bench_layers(cells, size_m, args.runs):.3f} ms")


if __name__ == "__main__":
    main()
