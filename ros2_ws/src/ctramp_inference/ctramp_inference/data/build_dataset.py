"""ctramp-build-dataset: environment bags -> npz shards + manifest.json (docs/dataset_format.md).

    ctramp-build-dataset --bags data/bags data/bags_test --out data/dataset --cells 128
    ctramp-build-dataset --bags data/bags --out data/dataset --val-seeds 90:100 --test-seeds 100:120
    ctramp-build-dataset --bags data/bags --out data/dataset_masked --masking --rotations 0

Splits are by environment seed, so no environment is in two splits: --test-seeds (default: seeds
>= 1,000,000, generated separately with ctramp-generate-dataset --seeds 1000000:...),
--val-seeds (default: seeds ending in 9 below the test range), train = the rest.
Unreadable bags (truncated, corrupt, no DONE) are reported by name and skipped. A full disk
stops the build with a clear message and leaves the finished shards intact; rerunning the same
command resumes an interrupted build (progress.json).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

from ctramp_inference.data.bag_reader import BagError, read_env_bag, seed_from_name
from ctramp_inference.data.samples import SampleConfig, make_pairs, make_triplets
from ctramp_inference.data.shards import JOURNAL, DiskFullError, Journal, ShardWriter

FORMAT_VERSION = 1
BUILDER_VERSION = "ctramp-build-dataset-1"
DEFAULT_TEST_SEED_MIN = 1_000_000
SPLITS = ("train", "val", "test")
KINDS = ("triplets", "pairs")


def parse_ranges(text: str | None) -> list[tuple[int, int]] | None:
    """'A:B,C:D,E' -> half-open ranges [(A, B), (C, D), (E, E + 1)]; None stays None."""
    if text is None:
        return None
    out = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if ":" in part:
            a, b = (int(v) for v in part.split(":", 1))
            if b <= a:
                raise ValueError(f"empty seed range {part!r}")
            out.append((a, b))
        else:
            out.append((int(part), int(part) + 1))
    return out


def _in(seed: int, ranges: list[tuple[int, int]]) -> bool:
    return any(a <= seed < b for a, b in ranges)


def assign_split(seed: int, val: list[tuple[int, int]] | None, test: list[tuple[int, int]] | None) -> str:
    if (seed >= DEFAULT_TEST_SEED_MIN) if test is None else _in(seed, test):
        return "test"
    if (seed % 10 == 9) if val is None else _in(seed, val):
        return "val"
    return "train"


def find_bags(roots: list[Path]) -> list[Path]:
    bags: list[Path] = []
    for root in roots:
        if (root / "metadata.yaml").is_file() or seed_from_name(root) is not None:
            bags.append(root)
        elif root.is_dir():
            bags.extend(sorted(p for p in root.iterdir() if p.is_dir() and seed_from_name(p) is not None))
        else:
            raise FileNotFoundError(f"--bags {root}: no such directory")
    return bags


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ctramp-build-dataset", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bags", nargs="+", type=Path, required=True,
                   help="directories of env_<seed>/ bags (or single bags)")
    p.add_argument("--out", type=Path, required=True, help="dataset directory")
    p.add_argument("--cells", type=int, default=128, help="output map cells per edge (divides the bag's)")
    p.add_argument("--rotations", default="0,1,2,3", help="quarter turns to emit, e.g. 0,1,2,3 or 0")
    p.add_argument("--val-seeds", help="validation seeds 'A:B[,C:D]' (default: seeds ending in 9)")
    p.add_argument("--test-seeds", help=f"test seeds 'A:B[,...]' (default: seeds >= {DEFAULT_TEST_SEED_MIN})")
    p.add_argument("--masking", action="store_true",
                   help="thesis variant: input = target with random rectangular unknown regions")
    p.add_argument("--traj-points", type=int, default=512, help="L: trajectory points kept per sample")
    p.add_argument("--min-time", type=float, default=10.0, help="earliest snapshot [s] for triplets")
    p.add_argument("--subtrajectories", type=int, default=2, help="sub-trajectory pairs per pair (0 = off)")
    p.add_argument("--max-shard-mb", type=float, default=200.0, help="shard size bound [MB]")
    p.add_argument("--overwrite", action="store_true", help="delete an existing dataset in --out first")
    p.add_argument("--no-progress", action="store_true")
    return p


def _sample_config(opts) -> SampleConfig:
    rotations = tuple(int(v) for v in opts.rotations.split(",") if v.strip())
    cfg = SampleConfig(cells=opts.cells, rotations=rotations, traj_points=opts.traj_points,
                       min_time_s=opts.min_time, masking=opts.masking, subtrajectories=opts.subtrajectories)
    cfg.validate()
    return cfg


def _clear_dataset(out: Path) -> None:
    for p in out.glob("*.npz*"):
        p.unlink()
    for name in (JOURNAL, "manifest.json"):
        (out / name).unlink(missing_ok=True)


def write_manifest(out: Path, journal: Journal, cfg: SampleConfig, size_m: float | None,
                   split_of: dict[int, str], versions: set[str], wall_s: float) -> dict:
    splits = {s: dict(seeds=[], triplet_shards=[], pair_shards=[], n_triplets=0, n_pairs=0) for s in SPLITS}
    for seed_str, split in sorted(split_of.items()):
        if journal.is_complete(int(seed_str), KINDS):
            splits[split]["seeds"].append(int(seed_str))
    for shard in journal.shards:
        entry = splits[shard["split"]]
        if shard["kind"] == "triplets":
            entry["triplet_shards"].append(shard["file"])
            entry["n_triplets"] += shard["n"]
        else:
            entry["pair_shards"].append(shard["file"])
            entry["n_pairs"] += shard["n"]
    size = 30.0 if size_m is None else size_m
    manifest = dict(
        format_version=FORMAT_VERSION, generator_version=",".join(sorted(versions)) or "unknown",
        builder_version=BUILDER_VERSION, map_cells=cfg.cells, size_m=size, resolution_m=size / cfg.cells,
        splits=splits, rotations=list(cfg.rotations), masking=cfg.masking, traj_points=cfg.traj_points,
        sample_config=asdict(cfg), skipped=[dict(bag=k, reason=v) for k, v in sorted(journal.skipped.items())],
        build_wall_s=round(wall_s, 2))
    tmp = out / "manifest.json.tmp"
    tmp.write_text(json.dumps(manifest, indent=1))
    tmp.replace(out / "manifest.json")
    return manifest


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    opts = parser.parse_args(argv)
    try:
        cfg = _sample_config(opts)
        val, test = parse_ranges(opts.val_seeds), parse_ranges(opts.test_seeds)
        if val and test and any(_in(s, test) for a, b in val for s in range(a, b)):
            raise ValueError("--val-seeds and --test-seeds overlap")
        if opts.max_shard_mb <= 0:
            raise ValueError("--max-shard-mb must be > 0")
        bags = find_bags(opts.bags)
    except (ValueError, FileNotFoundError) as exc:
        parser.error(str(exc))
    out: Path = opts.out
    out.mkdir(parents=True, exist_ok=True)
    if opts.overwrite:
        _clear_dataset(out)
    options = dict(sample=asdict(cfg), val=opts.val_seeds, test=opts.test_seeds)
    options["sample"]["rotations"] = list(cfg.rotations)
    try:
        journal = Journal.load_or_create(out, options)
    except ValueError as exc:
        print(f"ctramp-build-dataset: {exc}", file=sys.stderr)
        return 2
    writers = {k: ShardWriter(out, k, journal, int(opts.max_shard_mb * 1e6)) for k in KINDS}
    from tqdm import tqdm

    t0 = time.perf_counter()
    split_of: dict[str, str] = {}
    versions: set[str] = set()
    size_m: float | None = journal.size_m
    seen: dict[int, str] = {}
    try:
        for bag in tqdm(bags, unit="bag", disable=opts.no_progress, file=sys.stderr):
            seed = seed_from_name(bag)
            if seed in seen:
                journal.skipped[bag.name] = f"seed {seed} already read from {seen[seed]}"
                continue
            seen[seed] = str(bag)
            if not (bag / "DONE").is_file():
                journal.skipped[bag.name] = "no DONE file (incomplete environment)"
                print(f"ctramp-build-dataset: skipping {bag}: no DONE file", file=sys.stderr)
                continue
            split_of[str(seed)] = assign_split(seed, val, test)
            if journal.is_complete(seed, KINDS):
                continue
            try:
                env = read_env_bag(bag)
                if env.gt_height.shape[0] % cfg.cells:
                    raise BagError(f"{bag.name}: {env.gt_height.shape[0]}-cell maps cannot be reduced to {cfg.cells}")
                if size_m is not None and abs(env.size_m - size_m) > 1e-6:
                    raise BagError(f"{bag.name}: map size {env.size_m} m differs from the dataset's {size_m} m")
                samples = {"triplets": make_triplets(env, cfg), "pairs": make_pairs(env, cfg)}
            except BagError as exc:
                journal.skipped[bag.name] = str(exc)
                split_of.pop(str(seed))
                print(f"ctramp-build-dataset: skipping {bag}: {exc}", file=sys.stderr)
                continue
            journal.skipped.pop(bag.name, None)
            if size_m is None:
                size_m = env.size_m
                journal.size_m = size_m
            versions.add(env.generator_version)
            journal.totals[str(seed)] = {k: (len(v["env_seed"]) if v else 0) for k, v in samples.items()}
            for kind, arrays in samples.items():
                done = journal.already_flushed(seed, kind)
                if arrays and done < len(arrays["env_seed"]):
                    writers[kind].add(split_of[str(seed)], seed, {k: a[done:] for k, a in arrays.items()})
        for w in writers.values():
            w.flush_all()
        journal.save()
    except DiskFullError as exc:
        print(f"ctramp-build-dataset: {exc.strerror}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("ctramp-build-dataset: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    if not versions:  # resumed run: recover the versions from the bags' DONE files
        for bag in bags:
            try:
                versions.add(json.loads((bag / "DONE").read_text()).get("generator_version", ""))
            except (OSError, ValueError):
                pass
        versions.discard("")
    manifest = write_manifest(out, journal, cfg, size_m, split_of, versions, time.perf_counter() - t0)
    counts = ", ".join(f"{s}: {manifest['splits'][s]['n_triplets']} triplets / {manifest['splits'][s]['n_pairs']} pairs"
                       for s in SPLITS)
    print(f"ctramp-build-dataset: {counts}; {len(manifest['skipped'])} bags skipped", file=sys.stderr)
    for item in manifest["skipped"]:
        print(f"  skipped {item['bag']}: {item['reason']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
