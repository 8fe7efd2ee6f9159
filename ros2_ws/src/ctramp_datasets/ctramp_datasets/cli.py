"""ctramp-generate-dataset: one rosbag2 (MCAP) per seeded environment, headless, resumable.

    ctramp-generate-dataset --out data/bags --seeds 0:100 --workers 2
    ctramp-generate-dataset --out data/bags_test --seeds 1000000:1000020     # held-out test seeds
    ctramp-generate-dataset --out /tmp/bags --seeds 0:3 --sim-seconds 20 --cells 128   # quick look
    ctramp-generate-dataset --out /shared/bags --seeds 0:2000 --ray HEAD:6379   # on a Ray cluster
    ctramp-generate-dataset --out data/bags_rand --seeds 0:100 --randomize terrain,obstacles,lidar,speed
    ctramp-generate-dataset --out data/bags_rand --seeds 0:100 --world-config world.yaml --dem-file survey.npy

Each environment goes to <out>/env_<seed:06d>/ (a rosbag2 directory) and gets a DONE file
(json) when complete. A rerun skips environments with DONE and regenerates the others
(a partial directory from an interrupted run is removed first). Same seed + options = same bag,
whichever engine runs it: the local process pool (--workers) or Ray tasks (--ray, see ray_runner).

Randomised worlds and sensors (ctramp_sim.world_draw; docs/training.md): --randomize names the groups
drawn per environment at their default ranges, --world-config gives ranges in a YAML file, --dem-file
adds real elevation models to the terrain families. Each environment's draw is in its bag
(/world/config), its DONE file and the dataset manifest; such bags are generator version 3. Without
these options every bag is today's world, as before. A value out of range or an unusable elevation
model is an error (exit 2) naming it.
"""
from __future__ import annotations

import argparse
import errno
import json
import multiprocessing as mp
import os
import shutil
import sys
import time
from pathlib import Path

from ctramp_datasets import generator_version

DONE_NAME = "DONE"
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")


def parse_seeds(text: str) -> list[int]:
    """'0:100' (half-open range), '5' or '1,4,9' (and mixes: '0:3,10') -> sorted unique seeds."""
    seeds: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if ":" in part:
            a, b = part.split(":", 1)
            lo, hi = int(a), int(b)
            if hi <= lo:
                raise ValueError(f"empty seed range {part!r}")
            seeds.update(range(lo, hi))
        else:
            seeds.add(int(part))
    if not seeds or min(seeds) < 0:
        raise ValueError(f"--seeds must name non-negative seeds, got {text!r}")
    return sorted(seeds)


def env_dir(out: Path, seed: int) -> Path:
    return out / f"env_{seed:06d}"


def is_done(out: Path, seed: int) -> bool:
    return (env_dir(out, seed) / DONE_NAME).is_file()


def _limit_threads() -> None:
    """Worker initializer: one thread per process for numpy/OpenCV/torch (workers are the parallelism)."""
    for name in THREAD_ENV:
        os.environ[name] = "1"
    try:
        import cv2
        cv2.setNumThreads(1)
    except ImportError:
        pass
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def generate_one_single_threaded(args: tuple) -> dict:
    """Ray task entry point: Ray's workers get no pool initializer, so limit threads here."""
    _limit_threads()
    return generate_one(args)


def generate_one(args: tuple) -> dict:
    """Generate one environment (worker entry point). Returns a status dict, never raises."""
    seed, out, cfg = args
    from ctramp_datasets.episode import run_episode  # heavy imports only in workers

    path = env_dir(Path(out), seed)
    if path.exists():
        shutil.rmtree(path)
    try:
        result = run_episode(seed, path, cfg)
        done = dict(result.to_json(), generator_version=generator_version(cfg.randomization is not None),
                    bag_bytes=sum(f.stat().st_size for f in path.iterdir() if f.is_file()))
        tmp = path / (DONE_NAME + ".tmp")
        tmp.write_text(json.dumps(done, indent=1))
        tmp.replace(path / DONE_NAME)
        return {"seed": seed, "ok": True, **done}
    except OSError as exc:
        shutil.rmtree(path, ignore_errors=True)
        return {"seed": seed, "ok": False, "enospc": exc.errno == errno.ENOSPC, "error": repr(exc)}
    except Exception as exc:  # a failed environment must not stop the whole run
        shutil.rmtree(path, ignore_errors=True)
        return {"seed": seed, "ok": False, "enospc": False, "error": repr(exc)}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ctramp-generate-dataset", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, type=Path, help="output directory of env_<seed>/ bags")
    p.add_argument("--seeds", required=True, help="seeds: 'A:B' (half-open), 'N' or a comma list")
    p.add_argument("--robots", type=int, default=2, help="robots per environment (2..6)")
    p.add_argument("--sim-seconds", type=float, default=150.0, help="simulated seconds per environment")
    p.add_argument("--workers", type=int, default=2, help="parallel worker processes (--ray local: Ray CPUs)")
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="run environments as Ray tasks: 'local' (the default: a private instance with "
                        "--workers CPUs), 'auto' (the cluster this machine joined) or HOST:PORT / "
                        "ray://HOST:PORT; needs requirements-ray.txt; --out must be shared by all nodes")
    p.add_argument("--retries", type=int, default=2,
                   help="with --ray: resubmit a failed or lost environment up to this many times")
    p.add_argument("--with-points", action="store_true", help="also record /robotN/points (PointCloud2 in robotN/lidar, as the live sim publishes them)")
    p.add_argument("--with-variance", action="store_true", help="store the elevation-map variance layer too")
    p.add_argument("--lidar-rate-hz", type=float, default=2.0, help="LiDAR scans per second (live: 10)")
    p.add_argument("--lidar-steps", type=int, default=360, help="LiDAR azimuth steps per revolution")
    p.add_argument("--snapshot-period", type=float, default=5.0, help="seconds between map/trajectory snapshots")
    p.add_argument("--odom-rate-hz", type=float, default=10.0, help="odometry rate in the bag")
    p.add_argument("--cells", type=int, default=256, help="terrain / map grid cells per edge")
    p.add_argument("--size-m", type=float, default=30.0, help="environment edge length")
    p.add_argument("--costmap", choices=["own_map", "ground_truth"], default="own_map",
                   help="navigator obstacles: each robot's own elevation map (live-like) or the true mask")
    p.add_argument("--physics-hz", type=float, default=240.0)
    p.add_argument("--odom-noise", default="none", metavar="PRESET",
                   help="pose noise: none, jackal-wheel or bad (ctramp_sim/odom_noise_presets.py); the "
                        "robots map and share trajectories from their noisy odometry")
    p.add_argument("--randomize", metavar="GROUPS", default=None,
                   help="randomise these groups per environment at their default ranges: a comma list of "
                        "terrain, obstacles, lidar, speed (or 'all'); default: today's world")
    p.add_argument("--world-config", type=Path, metavar="FILE.yaml", default=None,
                   help="randomisation ranges per group (ctramp_sim/world_draw.py; docs/training.md); combines "
                        "with --randomize (the file's settings win for a group in both)")
    p.add_argument("--dem-file", action="append", default=[], metavar="FILE",
                   help="real elevation model (.npy/.png + .json sidecar, metres) to crop as terrain family "
                        "'dem'; repeatable; implies randomising the terrain")
    p.add_argument("--no-compress", action="store_true", help="uncompressed MCAP chunks")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def config_from_args(opts: argparse.Namespace):
    from ctramp_datasets.episode import EpisodeConfig
    from ctramp_sim.terrain import TerrainConfig

    cfg = EpisodeConfig(
        n_robots=opts.robots, sim_seconds=opts.sim_seconds,
        terrain=TerrainConfig(size_m=opts.size_m, cells=opts.cells),
        lidar_rate_hz=opts.lidar_rate_hz, lidar_horizontal_steps=opts.lidar_steps,
        snapshot_period_s=opts.snapshot_period, odom_rate_hz=opts.odom_rate_hz,
        costmap_source=opts.costmap, physics_hz=opts.physics_hz, with_points=opts.with_points,
        with_variance=opts.with_variance, compress=not opts.no_compress, odom_noise=opts.odom_noise,
        randomization=randomization_from_args(opts))
    cfg.validate()
    return cfg


def randomization_from_args(opts: argparse.Namespace):
    """The RandomizationSpec of --randomize / --world-config / --dem-file, None without them.
    ValueError (world_options.OptionError) names a bad value and its range; every elevation model
    is read once here, so an unusable one is refused before any environment starts."""
    from ctramp_sim.terrain_families import dem_crop_cells
    from ctramp_sim.terrain_files import read_heights
    from ctramp_sim.world_draw import RandomizationSpec

    spec = RandomizationSpec.from_groups(opts.randomize) if opts.randomize else None
    if opts.world_config is not None:
        from_file = RandomizationSpec.from_yaml(opts.world_config)
        spec = from_file if spec is None else spec.merged(from_file)
    if opts.dem_file:
        groups = dict(spec.groups) if spec is not None else {}
        terrain = dict(groups.get("terrain", {}))
        terrain["dem_files"] = tuple(terrain.get("dem_files", ())) + tuple(opts.dem_file)
        groups["terrain"] = terrain
        spec = RandomizationSpec(groups)
    if spec is None:
        return None
    for path in spec.groups.get("terrain", {}).get("dem_files", ()):
        try:
            heights, res, _ = read_heights(path)
            dem_crop_cells(heights.shape, res, opts.size_m, path)
        except (OSError, ValueError) as exc:
            raise ValueError(f"elevation model {exc}") from None
    return spec


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    opts = parser.parse_args(argv)
    try:
        seeds = parse_seeds(opts.seeds)
        if opts.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {opts.workers}")
        if opts.retries < 0:
            raise ValueError(f"--retries must be >= 0, got {opts.retries}")
        if opts.robots < 2:
            raise ValueError(f"--robots must be >= 2 (map completion needs a peer), got {opts.robots}")
        cfg = config_from_args(opts)
    except ValueError as exc:
        parser.error(str(exc))
    out: Path = opts.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"ctramp-generate-dataset: cannot create {out}: {exc}", file=sys.stderr)
        return 2
    todo = [s for s in seeds if not is_done(out, s)]
    print(f"ctramp-generate-dataset: {len(seeds)} environments, {len(seeds) - len(todo)} already done, "
          f"{len(todo)} to generate in {out}", file=sys.stderr)
    if not todo:
        return 0
    from tqdm import tqdm

    t0 = time.perf_counter()
    failures: list[dict] = []
    bar = tqdm(total=len(todo), unit="env", disable=opts.no_progress, file=sys.stderr)
    jobs = [(s, str(out), cfg) for s in todo]
    pool = results = None
    owns_ray = False
    try:
        if opts.ray is not None:
            from ctramp_datasets import ray_runner
            try:
                owns_ray = ray_runner.connect(opts.ray, opts.workers)
            except ray_runner.RayUnavailable as exc:
                bar.close()
                print(f"ctramp-generate-dataset: {exc}", file=sys.stderr)
                return 2
            results = ray_runner.run_tasks(generate_one_single_threaded, jobs, opts.retries)
        elif opts.workers == 1:
            _limit_threads()
            results = map(generate_one, jobs)
            pool = None
        else:
            for name in THREAD_ENV:  # inherited by the spawned workers before numpy loads
                os.environ[name] = "1"
            pool = mp.get_context("spawn").Pool(min(opts.workers, len(todo)), initializer=_limit_threads)
            results = pool.imap_unordered(generate_one, jobs)
        for res in results:
            bar.update(1)
            if not res["ok"]:
                failures.append(res)
                tries = f" after {res['attempts']} attempts" if res.get("attempts", 1) > 1 else ""
                bar.write(f"env {res['seed']}: FAILED{tries} {res['error']}")
                if res.get("enospc"):
                    bar.write(f"ctramp-generate-dataset: disk full writing {out}; finished environments are "
                              "intact, free space and rerun to continue")
                    break
        if pool is not None:
            pool.terminate() if failures and failures[-1].get("enospc") else pool.close()
            pool.join()
    except KeyboardInterrupt:
        if pool is not None:
            pool.terminate()
            pool.join()
        bar.close()
        print("ctramp-generate-dataset: interrupted; rerun to resume", file=sys.stderr)
        return 130
    finally:
        if hasattr(results, "close"):
            results.close()  # Ray: cancel what is still pending (after a disk-full break)
        if owns_ray:
            from ctramp_datasets import ray_runner
            ray_runner.shutdown()
    bar.close()
    wall = time.perf_counter() - t0
    print(f"ctramp-generate-dataset: {len(todo) - len(failures)} generated, {len(failures)} failed "
          f"in {wall:.1f} s", file=sys.stderr)
    if failures:
        print("ctramp-generate-dataset: failed seeds: " + ",".join(str(f["seed"]) for f in sorted(
            failures, key=lambda f: f["seed"])) + " (rerun to retry them)", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
