"""ctramp-select-default's offline part: the offline benchmark's core on validation data only.

A dataset given with --offline-data is used when it is validation data:
- its manifest has a ``val`` split with triplets (ctramp-build-dataset --val-seeds or
  --val-fraction, e.g. data/dataset or data/dataset_val60): that split, none of whose seeds may be a
  test seed (1,000,000-1,999,999) unless they are a held-out val set's; or
- it is a val set of the held-out suite (ctramp_inference/config/ood_suite.yaml, role ``val``), by
  its dataset path or by its seeds lying in the set's block: the set's split.
Anything else (a test split only, a test set of the suite, today's test environments) is refused,
saying why: test data is never used for a design choice (docs/ood.md).

Each candidate runs on the same samples, picked as ctramp-benchmark picks them (the first
``n_envs`` environments in sorted order, ``samples_per_env`` each, seed 0) through
ctramp_inference.benchmark.core.run: a model candidate with its fill-rule overrides, beside the
nearest fill of exactly its cells (nearest_same_cells); ``nearest`` alone; ``none`` has no
offline numbers. Statistics are the benchmark's: means over environments, 95 % bootstrap CIs.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from ctramp_nav_eval.validation_seeds import RESERVED
from ctramp_nav_eval.variants import Candidate, load_predictor

TEST_SEEDS = RESERVED[1][:2]
METRICS = ("region_precision", "region_recall", "terrain_mae_both_ground_m", "obstacle_iou", "terrain_mae_m")
SAME_CELLS_METRICS = ("terrain_mae_both_ground_m", "obstacle_iou")


class OfflineDataError(ValueError):
    """A dataset or model the offline part cannot use; the message names it and why."""


@dataclass(frozen=True)
class OfflineSet:
    name: str               # as the tables show it
    dataset: Path
    split: str
    seeds: tuple[int, ...]
    what: str               # where its validation role comes from


def _suite_sets(suite_path: Path | None):
    from ctramp_inference.benchmark.suite import DEFAULT_SUITE, SuiteError, load_suite
    try:
        return load_suite(suite_path or DEFAULT_SUITE).sets
    except SuiteError as exc:
        raise OfflineDataError(str(exc)) from None


def _seeds(manifest: dict, split: str) -> tuple[int, ...]:
    from ctramp_inference.benchmark.core import check_unseen
    try:
        return tuple(check_unseen(manifest, split))
    except ValueError as exc:
        raise OfflineDataError(str(exc)) from None


def resolve_set(path: Path, suite_sets) -> OfflineSet:
    """The validation data of one --offline-data directory (OfflineDataError when it has none)."""
    from ctramp_inference.benchmark.core import load_manifest
    try:
        manifest = load_manifest(path)
    except FileNotFoundError as exc:
        raise OfflineDataError(str(exc)) from None
    with_triplets = sorted(k for k, v in manifest.get("splits", {}).items() if v.get("triplet_shards"))
    here = Path(path).resolve()

    def suite_set_of(seeds: tuple[int, ...]):
        for s in suite_sets:
            if s.dataset.resolve() == here or (seeds and all(s.seeds[0] <= x < s.seeds[1] for x in seeds)):
                return s
        return None

    if "val" in with_triplets:
        seeds = _seeds(manifest, "val")
        test = [x for x in seeds if TEST_SEEDS[0] <= x < TEST_SEEDS[1]]
        owner = suite_set_of(seeds)
        if test and not (owner is not None and owner.role == "val"):
            raise OfflineDataError(f"{path}: its val split holds test seeds ({test[0]}, ...; "
                                   f"{TEST_SEEDS[0]:,}-{TEST_SEEDS[1] - 1:,}); test data is never used for a "
                                   "design choice")
        return OfflineSet(f"{path}:val", Path(path), "val", seeds, "val split")
    for split in with_triplets:
        seeds = _seeds(manifest, split)
        owner = suite_set_of(seeds)
        if owner is None:
            continue
        if owner.role != "val":
            raise OfflineDataError(f"{path}: the held-out suite's {owner.role} set {owner.name!r}; test sets are "
                                   "never used for a design choice (docs/ood.md); give a val set "
                                   f"({', '.join(s.name for s in suite_sets if s.role == 'val')})")
        outside = [x for x in seeds if not owner.seeds[0] <= x < owner.seeds[1]]
        if outside or split != owner.split:
            raise OfflineDataError(f"{path}: split {split!r} does not hold set {owner.name!r}'s seeds "
                                   f"{owner.seeds_text} only: not the dataset the suite describes")
        return OfflineSet(owner.name, Path(path), split, seeds, f"held-out val set ({owner.varies})")
    raise OfflineDataError(f"{path}: no val split (its splits with triplets: {', '.join(with_triplets) or 'none'}) "
                           "and not a val set of the held-out suite "
                           f"({', '.join(s.name for s in suite_sets if s.role == 'val')}); selection reads "
                           "validation data only")


def resolve_sets(paths: Sequence[Path], suite_path: Path | None = None) -> list[OfflineSet]:
    """Every --offline-data directory's validation data, or OfflineDataError naming the ones refused."""
    suite_sets = _suite_sets(suite_path) if paths else ()
    out, problems = [], []
    for path in paths:
        try:
            out.append(resolve_set(Path(path), suite_sets))
        except OfflineDataError as exc:
            problems.append(str(exc))
    if problems:
        raise OfflineDataError("; ".join(problems))
    return out


def _methods(c: Candidate, size_m: float, set_name: str) -> dict:
    """The benchmark Method of a candidate ({} for none): its model with the fill overrides, or nearest."""
    from ctramp_inference.baselines import NearestFillPredictor
    from ctramp_inference.benchmark.core import Method
    if c.prediction == "none":
        return {}
    if c.prediction == "nearest":
        return {"nearest": Method("nearest", "ok", "non-learned", NearestFillPredictor())}
    predictor = load_predictor(c.model_dir, c.prediction, c.fill)
    if abs(predictor.cfg.size_m - size_m) > 1e-6:
        raise OfflineDataError(f"candidate {c.name!r}: {c.model_dir}/{c.prediction} is for {predictor.cfg.size_m} m "
                               f"maps, {set_name}'s are {size_m} m")
    return {c.prediction: Method(c.prediction, "ok", f"{c.model_dir} {dict(c.fill)}", predictor)}


def offline_metrics(candidates: Sequence[Candidate], sets: Sequence[OfflineSet], n_envs: int,
                    samples_per_env: int, seed: int = 0) -> dict[str, dict[str, dict]]:
    """candidate name -> set name -> metric -> {mean, lo, hi, n_envs} (METRICS, and same_cells_<m>
    for a model candidate: its nearest_same_cells row's); none candidates get {}."""
    from ctramp_inference.benchmark.analysis import same_cells_name, summarize
    from ctramp_inference.benchmark.core import load_manifest, run, select_samples
    out: dict[str, dict[str, dict]] = {c.name: {} for c in candidates}
    for s in sets:
        manifest = load_manifest(s.dataset)
        size_m = float(manifest.get("size_m", 30.0))
        samples = select_samples(s.dataset, manifest, s.split, n_envs, samples_per_env, seed)
        if not samples:
            raise OfflineDataError(f"{s.dataset}: no {s.split} triplets")
        for c in candidates:
            methods = _methods(c, size_m, s.name)
            if not methods:
                continue
            (name,) = methods
            summary = summarize(run(samples, methods, size_m, n_panels=0), seed=seed)
            m = {k: summary[name][k] for k in METRICS}
            ref = summary.get(same_cells_name(name))
            if ref is not None:
                m.update({f"same_cells_{k}": ref[k] for k in SAME_CELLS_METRICS})
            out[c.name][s.name] = m
    return out
