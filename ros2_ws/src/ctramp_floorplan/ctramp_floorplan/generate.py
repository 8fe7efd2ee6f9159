"""Make the 2D crop data set (``ctramp-generate-2d``): plans -> exploration -> frontier crops.

    ctramp-generate-2d --config cpu --out data/floorplan2d                 # generated office plans
    ctramp-generate-2d --config cpu --out data/floorplan2d --stats-only    # plan statistics only
    ctramp-generate-2d --config cpu --out data/kth2d --kth-dir KTH/        # KTH XML plans instead

Each split's plans come from its seed range in the config (``data.train_plans`` ...), so test
plans are never seen in training. With ``--kth-dir`` the XML files are split by a CRC32 of their
path (1 in 10 to test, 1 in 10 to val). A plan with no free space, or a KTH file that does not
parse, is skipped with a warning and listed under ``skipped`` in the manifest.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
import zlib
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ctramp_floorplan.configs import RunConfig, config_from_dict, load_config
from ctramp_floorplan.crops import sample_crops
from ctramp_floorplan.dataset import FORMAT_VERSION, SPLITS, write_split
from ctramp_floorplan.exploration import NoFreeSpaceError, explore
from ctramp_floorplan.generator import generate_floor_plan
from ctramp_floorplan.grid import FloorPlan
from ctramp_floorplan.kth import KTHFormatError, load_kth_dir
from ctramp_floorplan.stats import aggregate_statistics, plan_statistics, statistics_table


def process_plan(plan: FloorPlan, cfg: RunConfig, key: int) -> dict:
    """Explore one plan and cut its crops; ``{"skip": reason}`` if it has no free space."""
    rng = np.random.default_rng([cfg.seed, key])
    try:
        record = explore(plan, cfg.exploration, rng)
    except NoFreeSpaceError as exc:
        return {"skip": str(exc)}
    d = cfg.data
    codes, meta = sample_crops(record, plan, d.crop_cells, d.target_cells, d.crops_per_plan,
                               d.min_unknown_fraction, d.min_building_fraction, rng)
    return {"codes": codes, "meta": meta, "steps": len(record.snapshots),
            "coverage": record.coverage[-1] if record.coverage else 0.0,
            "path_m": record.path_length_m}


def _stats_only(plan: FloorPlan) -> dict:
    return {} if plan.free.any() else {"skip": f"{plan.name or 'plan'}: the plan has no free space"}


def _seed_job(args: tuple[int, dict, bool]) -> tuple[int, dict | None, dict]:
    seed, cfg_dict, stats_only = args
    cfg = config_from_dict(cfg_dict)
    plan = generate_floor_plan(seed, cfg.generator)
    return seed, plan_statistics(plan), _stats_only(plan) if stats_only else process_plan(plan, cfg, seed)


def _generated_jobs(cfg: RunConfig, split: str, workers: int, limit: int | None,
                    stats_only: bool) -> Iterator:
    lo, hi = getattr(cfg.data, f"{split}_plans")
    jobs = [(s, cfg.to_dict(), stats_only) for s in list(range(lo, hi))[:limit]]
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            yield from pool.map(_seed_job, jobs)
    else:
        yield from map(_seed_job, jobs)


def _kth_jobs(cfg: RunConfig, split: str, loaded: list, stats_only: bool) -> Iterator:
    for index, (path, plan) in enumerate(loaded):
        if _kth_split(path) != split:
            continue
        if isinstance(plan, KTHFormatError):
            yield index, None, {"skip": str(plan)}
        else:
            yield index, plan_statistics(plan), _stats_only(plan) if stats_only else process_plan(plan, cfg, index)


def _kth_split(path: Path) -> str:
    h = zlib.crc32(str(path.name).encode()) % 10
    return "test" if h == 0 else "val" if h == 1 else "train"


def make_split(cfg: RunConfig, split: str, out_dir: Path, jobs: Iterator, n_jobs: int,
               stats_only: bool) -> tuple[dict, list[dict]]:
    """Run a split's jobs; (manifest entry, per-plan statistics). Writes <split>.npz."""
    codes, plans, metas, per_plan, skipped, explored = [], [], [], [], [], []
    for key, stats, out in tqdm(jobs, total=n_jobs, desc=f"{split} plans", mininterval=5.0):
        if "skip" in out:
            warnings.warn(f"{split} plan {key}: {out['skip']}; skipped", stacklevel=2)
            skipped.append({"plan": key, "reason": out["skip"]})
            continue
        per_plan.append(stats)
        if stats_only:
            continue
        codes.append(out["codes"])
        plans.append(np.full(len(out["codes"]), key, np.int64))
        metas.append(out["meta"])
        explored.append({"plan": key, "crops": len(out["codes"]), "steps": out["steps"],
                         "coverage": round(float(out["coverage"]), 4), "path_m": round(out["path_m"], 1)})
    entry = {"plans": [p["name"] for p in per_plan], "skipped": skipped,
             "statistics": aggregate_statistics(per_plan) if per_plan else {}, "exploration": explored}
    if not stats_only:
        c = cfg.data.crop_cells
        all_codes = np.concatenate(codes) if codes else np.zeros((0, c, c), np.uint8)
        entry["files"] = write_split(out_dir, split, all_codes,
                                    np.concatenate(plans) if plans else np.zeros(0, np.int64),
                                    np.concatenate(metas) if metas else np.zeros((0, 3), np.int32))
        entry["crops"] = int(all_codes.shape[0])
    return entry, per_plan


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="ctramp-generate-2d", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="cpu", help="preset name (cpu, paper) or a YAML file")
    ap.add_argument("--out", required=True, help="data directory to write")
    ap.add_argument("--splits", nargs="+", default=list(SPLITS), choices=SPLITS)
    ap.add_argument("--workers", type=int, default=1, help="processes for generated plans")
    ap.add_argument("--limit-plans", type=int, default=None, help="at most N plans per split (smoke runs)")
    ap.add_argument("--stats-only", action="store_true", help="plan statistics only, no crops")
    ap.add_argument("--kth-dir", default=None, help="use the KTH XML files under DIR instead of generated plans")
    args = ap.parse_args(argv)

    cfg = load_config(args.config)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    loaded = load_kth_dir(args.kth_dir, resolution_m=cfg.generator.resolution_m) if args.kth_dir else None
    manifest = {"format_version": FORMAT_VERSION, "config": cfg.to_dict(),
                "source": f"kth:{args.kth_dir}" if loaded is not None else "generated", "splits": {}}
    t0 = time.monotonic()
    all_plans: list[dict] = []
    for split in args.splits:
        if loaded is not None:
            n = sum(_kth_split(p) == split for p, _ in loaded)
            jobs = _kth_jobs(cfg, split, loaded, args.stats_only)
        else:
            lo, hi = getattr(cfg.data, f"{split}_plans")
            n = min(hi - lo, args.limit_plans or hi - lo)
            jobs = _generated_jobs(cfg, split, args.workers, args.limit_plans, args.stats_only)
        entry, per_plan = make_split(cfg, split, out_dir, jobs, n, args.stats_only)
        all_plans += per_plan
        if loaded is None:
            lo, _ = getattr(cfg.data, f"{split}_plans")
            entry["plan_seeds"] = [lo, lo + n]
        manifest["splits"][split] = entry
        print(f"{split}: {len(entry['plans'])} plans, {entry.get('crops', 0)} crops, "
              f"{len(entry['skipped'])} skipped")
    manifest["wall_s"] = round(time.monotonic() - t0, 1)
    manifest["statistics_all"] = aggregate_statistics(all_plans) if all_plans else {}
    (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    if all_plans:
        print(statistics_table(manifest["statistics_all"], label=f"{len(all_plans)} plans"))
    print(f"wrote {out_dir / 'manifest.json'} in {manifest['wall_s']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
