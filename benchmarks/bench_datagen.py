"""End-to-end dataset throughput: seeds -> bags (ctramp-generate-dataset) -> shards (ctramp-build-dataset).

    .venv/bin/python benchmarks/bench_datagen.py                       # defaults: 3 runs x 2 envs, 2 workers
    .venv/bin/python benchmarks/bench_datagen.py --runs 5 --envs 4 --sim-seconds 150 --workers 2
    .venv/bin/python benchmarks/bench_datagen.py --envs 4 --ray local   # the same on Ray tasks

Prints per run and the median of: map-completion triplets per hour (with the 4 rotations, and
per rotation = distinct observer/peer/time triplets), pairs per hour, wall seconds per
environment, bag size per environment. Every run uses fresh seeds in a temporary directory.
With --ray, Ray is started (or joined) once before the runs and its start-up time is printed
apart: the runs measure the engine's steady-state throughput, as on a long cluster run.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from ctramp_inference.data.build_dataset import main as build_main
from ctramp_datasets.cli import main as generate_main


def one_run(root: Path, first_seed: int, opts) -> dict:
    bags, ds = root / "bags", root / "dataset"
    t0 = time.perf_counter()
    rc = generate_main(["--out", str(bags), "--seeds", f"{first_seed}:{first_seed + opts.envs}",
                        "--workers", str(opts.workers), "--sim-seconds", str(opts.sim_seconds),
                        "--robots", str(opts.robots), "--no-progress",
                        *(["--ray", opts.ray] if opts.ray else [])])
    t_gen = time.perf_counter() - t0
    if rc != 0:
        raise SystemExit(f"generation failed with exit code {rc}")
    rc = build_main(["--bags", str(bags), "--out", str(ds), "--cells", str(opts.cells), "--no-progress"])
    wall = time.perf_counter() - t0
    if rc != 0:
        raise SystemExit(f"build failed with exit code {rc}")
    manifest = json.loads((ds / "manifest.json").read_text())
    n_tri = sum(s["n_triplets"] for s in manifest["splits"].values())
    n_pairs = sum(s["n_pairs"] for s in manifest["splits"].values())
    n_rot = len(manifest["rotations"])
    bag_mb = [sum(f.stat().st_size for f in env.iterdir()) / 1e6 for env in sorted(bags.iterdir())]
    dones = [json.loads((env / "DONE").read_text()) for env in sorted(bags.iterdir())]
    return dict(wall_s=wall, gen_s=t_gen, build_s=wall - t_gen, triplets=n_tri, pairs=n_pairs,
                triplets_per_h=n_tri / wall * 3600, triplets_per_h_unrotated=n_tri / n_rot / wall * 3600,
                pairs_per_h=n_pairs / wall * 3600, s_per_env=wall / opts.envs,
                bag_mb_per_env=statistics.mean(bag_mb),
                goals_skipped=sum(sum(d["goals_skipped"]) for d in dones),
                goals_reached=sum(sum(d["goals_reached"]) for d in dones))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--envs", type=int, default=2, help="environments per run")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--robots", type=int, default=2)
    p.add_argument("--sim-seconds", type=float, default=150.0)
    p.add_argument("--cells", type=int, default=128, help="dataset map cells")
    p.add_argument("--ray", default=None, metavar="ADDRESS", help="generate on Ray (local, auto, HOST:PORT)")
    p.add_argument("--seed-offset", type=int, default=10_000, help="first seed (alternate engines on new seeds)")
    opts = p.parse_args(argv)
    if opts.ray:
        from ctramp_datasets import ray_runner
        t0 = time.perf_counter()
        ray_runner.connect(opts.ray, opts.workers)
        print(f"Ray ({opts.ray}) started in {time.perf_counter() - t0:.1f} s (not counted in the runs)", flush=True)
    results = []
    for run in range(opts.runs):
        with tempfile.TemporaryDirectory(prefix="bench_datagen_") as tmp:
            r = one_run(Path(tmp), opts.seed_offset + run * opts.envs, opts)
        results.append(r)
        print(f"run {run}: {r['triplets']} triplets, {r['pairs']} pairs in {r['wall_s']:.1f} s "
              f"(generate {r['gen_s']:.1f} s, build {r['build_s']:.1f} s); "
              f"{r['triplets_per_h']:.0f} triplets/h ({r['triplets_per_h_unrotated']:.0f} unrotated), "
              f"bag {r['bag_mb_per_env']:.2f} MB/env, goals reached/skipped {r['goals_reached']}/{r['goals_skipped']}",
              flush=True)
    med = {k: statistics.median(r[k] for r in results) for k in results[0]}
    print(f"median over {opts.runs} runs ({opts.envs} envs x {opts.sim_seconds:g} s sim, {opts.robots} robots, "
          f"{opts.workers} workers, {opts.cells}-cell shards, {'Ray ' + opts.ray if opts.ray else 'process pool'}):")
    print(f"  triplets/hour           {med['triplets_per_h']:.0f}  (all rotations)")
    print(f"  triplets/hour unrotated {med['triplets_per_h_unrotated']:.0f}")
    print(f"  pairs/hour              {med['pairs_per_h']:.0f}")
    print(f"  wall s / environment    {med['s_per_env']:.1f}")
    print(f"  bag MB / environment    {med['bag_mb_per_env']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
