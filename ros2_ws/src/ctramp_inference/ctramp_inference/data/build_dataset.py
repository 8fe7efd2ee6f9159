"""ctramp-build-dataset: environment bags -> npz shards + manifest.json (docs/dataset_format.md).

    ctramp-build-dataset --bags data/bags --out data/dataset --cells 128
    ctramp-build-dataset --bags data/bags --out data/dataset --val-seeds 90:100 --test-seeds 100:120
    ctramp-build-dataset --bags data/bags --out data/dataset --val-seeds ends-in-9   # the old default
    ctramp-build-dataset --bags data/bags --out data/dataset_masked --masking --rotations 0

Splits are by environment seed, so no environment is in two splits. Test: --test-seeds 'A:B'
(default: seeds >= 1,000,000, e.g. generated with ctramp-generate-dataset --seeds 1000000:...).
Val, among the other seeds: --val-seeds 'A:B[,C:D]' or 'ends-in-9', else --val-fraction F
(default 0.1): F of them, at least one whenever there are >= 2, evenly spaced in sorted seed
order (for seeds 0:N with N a multiple of 10 that is exactly the seeds ending in 9). Train: the
rest. The rule used is in manifest.json ("split_rule").
Unreadable bags (truncated, corrupt, no DONE) are reported by name and skipped. A full disk
stops the build with a clear message and leaves the finished shards intact; rerunning the same
command resumes an interrupted build (progress.json).
Bags of different generator versions (their DONE files) are refused, naming the versions and bags,
unless --allow-mixed-versions. The world and sensor each randomised environment was drawn with
(ctramp-generate-dataset --randomize) is copied into manifest.json ("world_draws", by seed).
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


ENDS_IN_9 = "ends-in-9"
DEFAULT_VAL_FRACTION = 0.1


def is_test_seed(seed: int, test: list[tuple[int, int]] | None) -> bool:
    return seed >= DEFAULT_TEST_SEED_MIN if test is None else _in(seed, test)


def choose_val_seeds(seeds: list[int], val_seeds: str | None, fraction: float) -> set[int]:
    """Val seeds among the non-test ``seeds``: an explicit 'A:B' list, 'ends-in-9', or ``fraction``
    of them (>= 1 when there are >= 2), evenly spaced in sorted order."""
    if val_seeds == ENDS_IN_9:
        return {s for s in seeds if s % 10 == 9}
    if val_seeds is not None:
        ranges = parse_ranges(val_seeds)
        return {s for s in seeds if _in(s, ranges)}
    ordered = sorted(set(seeds))
    if len(ordered) < 2 or fraction <= 0:
        return set()
    n_val = min(len(ordered) - 1, max(1, round(fraction * len(ordered))))
    return {ordered[(k + 1) * len(ordered) // n_val - 1] for k in range(n_val)}


def split_rule(opts) -> dict[str, str]:
    """Human-readable split rule for the manifest."""
    test = f"seeds {opts.test_seeds}" if opts.test_seeds else f"seeds >= {DEFAULT_TEST_SEED_MIN}"
    if opts.val_seeds == ENDS_IN_9:
        val = "seeds ending in 9"
    elif opts.val_seeds:
        val = f"seeds {opts.val_seeds}"
    else:
        val = f"fraction {opts.val_fraction} of the non-test seeds (>= 1 of >= 2), evenly spaced"
    return {"test": test, "val": val, "train": "the other seeds"}


_SPLIT_HINT = {
    "train": "generate more environments",
    "val": "ctramp-train needs one: >= 2 non-test environments, or --val-seeds / --val-fraction",
    "test": "ctramp-benchmark needs one: --test-seeds A:B, or seeds >= 1000000",
}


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
    p.add_argument("--val-seeds", help=f"validation seeds 'A:B[,C:D]' or '{ENDS_IN_9}' (overrides --val-fraction)")
    p.add_argument("--val-fraction", type=float, default=DEFAULT_VAL_FRACTION,
                   help="fraction of the non-test environments for validation, >= 1 when there are >= 2")
    p.add_argument("--test-seeds", help=f"test seeds 'A:B[,...]' (default: seeds >= {DEFAULT_TEST_SEED_MIN})")
    p.add_argument("--masking", action="store_true",
                   help="thesis variant: input = target with random rectangular unknown regions")
    p.add_argument("--traj-points", type=int, default=512, help="L: trajectory points kept per sample")
    p.add_argument("--min-time", type=float, default=10.0, help="earliest snapshot [s] for triplets")
    p.add_argument("--subtrajectories", type=int, default=2, help="sub-trajectory pairs per pair (0 = off)")
    p.add_argument("--max-shard-mb", type=float, default=200.0, help="shard size bound [MB]")
    p.add_argument("--overwrite", action="store_true", help="delete an existing dataset in --out first")
    p.add_argument("--allow-mixed-versions", action="store_true",
                   help="build from bags of several generator versions (default: refused, naming them)")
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


def read_done_files(bags: list[Path]) -> dict[str, dict]:
    """bag name -> its DONE file's fields, for the bags that have a readable one."""
    out = {}
    for bag in bags:
        try:
            out[bag.name] = json.loads((bag / "DONE").read_text())
        except (OSError, ValueError):
            continue
    return out


def mixed_versions(done: dict[str, dict]) -> str:
    """'' when the bags share one generator version, else a sentence naming each version's bags."""
    by_version: dict[str, list[str]] = {}
    for name, fields in sorted(done.items()):
        by_version.setdefault(str(fields.get("generator_version") or "unknown"), []).append(name)
    if len(by_version) <= 1:
        return ""
    parts = [f"{v}: {len(names)} bags ({', '.join(names[:3])}{', ...' if len(names) > 3 else ''})"
             for v, names in sorted(by_version.items())]
    return ("the bags mix generator versions - " + "; ".join(parts)
            + ". Build one dataset per version, or pass --allow-mixed-versions")


def write_manifest(out: Path, journal: Journal, cfg: SampleConfig, size_m: float | None,
                   split_of: dict[int, str], versions: set[str], wall_s: float,
                   rule: dict[str, str] | None = None, world_draws: dict[str, dict] | None = None) -> dict:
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
        splits=splits, split_rule=rule or {}, rotations=list(cfg.rotations), masking=cfg.masking,
        traj_points=cfg.traj_points,
        sample_config=asdict(cfg), skipped=[dict(bag=k, reason=v) for k, v in sorted(journal.skipped.items())],
        build_wall_s=round(wall_s, 2))
    if world_draws:   # randomised environments: seed -> the world and sensor drawn (ctramp_sim.world_draw)
        manifest["world_draws"] = {s: world_draws[s] for s in sorted(world_draws, key=int) if s in split_of}
    tmp = out / "manifest.json.tmp"
    tmp.write_text(json.dumps(manifest, indent=1))
    tmp.replace(out / "manifest.json")
    return manifest


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    opts = parser.parse_args(argv)
    try:
        cfg = _sample_config(opts)
        test = parse_ranges(opts.test_seeds)
        val = None if opts.val_seeds == ENDS_IN_9 else parse_ranges(opts.val_seeds)
        if val and test and any(_in(s, test) for a, b in val for s in range(a, b)):
            raise ValueError("--val-seeds and --test-seeds overlap")
        if opts.max_shard_mb <= 0:
            raise ValueError("--max-shard-mb must be > 0")
        if not 0.0 <= opts.val_fraction < 1.0:
            raise ValueError(f"--val-fraction must be in [0, 1), got {opts.val_fraction}")
        bags = find_bags(opts.bags)
    except (ValueError, FileNotFoundError) as exc:
        parser.error(str(exc))
    if not bags:
        where = " ".join(str(b) for b in opts.bags)
        print(f"ctramp-build-dataset: no env_<seed> bags in {where} "
              f"(make them with ctramp-generate-dataset --out {opts.bags[0]} --seeds 0:8)", file=sys.stderr)
        return 2
    done_files = read_done_files(bags)
    mixed = mixed_versions(done_files)
    if mixed and not opts.allow_mixed_versions:
        print(f"ctramp-build-dataset: {mixed}", file=sys.stderr)
        return 2
    out: Path = opts.out
    out.mkdir(parents=True, exist_ok=True)
    if opts.overwrite:
        _clear_dataset(out)
    complete = sorted({s for b in bags if (b / "DONE").is_file() and (s := seed_from_name(b)) is not None})
    val_set = choose_val_seeds([s for s in complete if not is_test_seed(s, test)], opts.val_seeds,
                               opts.val_fraction)
    options = dict(sample=asdict(cfg), val=opts.val_seeds, test=opts.test_seeds, val_env_seeds=sorted(val_set))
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
            split_of[str(seed)] = "test" if is_test_seed(seed, test) else "val" if seed in val_set else "train"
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
    draws = {str(seed_from_name(Path(name))): f["world_draw"] for name, f in done_files.items()
             if f.get("world_draw") and seed_from_name(Path(name)) is not None}
    manifest = write_manifest(out, journal, cfg, size_m, split_of, versions, time.perf_counter() - t0,
                              split_rule(opts), draws)
    counts = ", ".join(f"{s}: {manifest['splits'][s]['n_triplets']} triplets / {manifest['splits'][s]['n_pairs']} pairs"
                       for s in SPLITS)
    print(f"ctramp-build-dataset: {counts}; {len(manifest['skipped'])} bags skipped", file=sys.stderr)
    for item in manifest["skipped"]:
        print(f"  skipped {item['bag']}: {item['reason']}", file=sys.stderr)
    for split in SPLITS:
        if not manifest["splits"][split]["seeds"]:
            print(f"ctramp-build-dataset: warning: no {split} environments in {out} "
                  f"({_SPLIT_HINT[split]})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
