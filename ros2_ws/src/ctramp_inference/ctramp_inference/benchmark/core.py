"""The offline benchmark's core: test samples, the methods, and every method on every sample.

ctramp-benchmark (cli.py: one dataset) and its held-out suite (ood.py: several) both run it; the
rules (unseen seeds, the nearest_same_cells reference, per-environment means) are in cli.py's
docstring, which is the command's help.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from ctramp_inference import metrics as M
from ctramp_inference.baselines import NON_LEARNED, OraclePredictor, nearest_on_cells
from ctramp_inference.benchmark.analysis import NON_LEARNED_REFERENCES, same_cells_name
from ctramp_inference.models.ensemble import METHODS

LEARNED_METHODS: tuple[str, ...] = tuple(METHODS)   # a method added to the models appears here
ALL_METHODS = LEARNED_METHODS + NON_LEARNED_REFERENCES + ("oracle",)


@dataclass
class Sample:
    input_height: np.ndarray   # (C, C) float32, NaN unknown
    target_height: np.ndarray
    gt_height: np.ndarray
    gt_obstacle: np.ndarray    # (C, C) bool
    peer_traj: np.ndarray      # (L, 2) float32, valid points only
    env_seed: int
    rotation: int
    t_s: float
    shard: str
    row: int


@dataclass
class Method:
    name: str
    status: str                # "ok" | "missing" | "error"
    detail: str = ""
    predictor: Any = None


@dataclass
class BenchmarkResult:
    samples: list[Sample]
    methods: dict[str, Method]
    rows: list[dict[str, Any]] = field(default_factory=list)          # one per (method, sample)
    curves: dict[str, list[M.Curve]] = field(default_factory=dict)
    predictions: dict[str, list[Any]] = field(default_factory=dict)   # first n_panels samples
    references: dict[str, str] = field(default_factory=dict)          # nearest_same_cells[M] -> M


def load_manifest(dataset_dir: Path) -> dict[str, Any]:
    path = Path(dataset_dir) / "manifest.json"
    if not path.is_file():
        raise FileNotFoundError(f"no manifest.json in {dataset_dir}")
    return json.loads(path.read_text())


def check_unseen(manifest: dict[str, Any], split: str) -> list[int]:
    """Seeds of ``split``; ValueError when any of them is also in another split (leakage)."""
    splits = manifest.get("splits", {})
    if split not in splits:
        raise ValueError(f"split {split!r} not in manifest (has {sorted(splits)})")
    seeds = [int(s) for s in splits[split].get("seeds", [])]
    for other, info in splits.items():
        if other == split:
            continue
        shared = set(seeds) & {int(s) for s in info.get("seeds", [])}
        if shared:
            raise ValueError(f"{len(shared)} {split} seeds also in {other}: {sorted(shared)[:5]}...")
    return seeds


def select_samples(dataset_dir: Path, manifest: dict[str, Any], split: str, n_envs: int,
                   samples_per_env: int, seed: int) -> list[Sample]:
    """First ``n_envs`` environments (sorted seeds) of the split, ``samples_per_env`` rows each."""
    shards = manifest["splits"][split].get("triplet_shards", [])
    index: dict[int, list[tuple[str, int]]] = {}
    for shard in shards:
        with np.load(Path(dataset_dir) / shard) as f:
            for row, s in enumerate(f["env_seed"]):
                index.setdefault(int(s), []).append((shard, row))
    rng = np.random.default_rng(seed)
    chosen: dict[str, list[int]] = {}
    for env in sorted(index)[:n_envs]:
        rows = index[env]
        pick = rng.choice(len(rows), size=min(samples_per_env, len(rows)), replace=False)
        for k in sorted(pick):
            chosen.setdefault(rows[k][0], []).append(rows[k][1])
    samples: list[Sample] = []
    for shard, rows in chosen.items():
        with np.load(Path(dataset_dir) / shard) as f:
            arrays = {k: f[k] for k in ("input_height", "target_height", "gt_height", "gt_obstacle",
                                        "peer_traj", "peer_traj_len", "env_seed", "rotation", "t_s")}
        for r in rows:
            n = int(arrays["peer_traj_len"][r])
            samples.append(Sample(
                input_height=arrays["input_height"][r].astype(np.float32),
                target_height=arrays["target_height"][r].astype(np.float32),
                gt_height=arrays["gt_height"][r].astype(np.float32),
                gt_obstacle=arrays["gt_obstacle"][r].astype(bool),
                peer_traj=arrays["peer_traj"][r, :n].astype(np.float32),
                env_seed=int(arrays["env_seed"][r]), rotation=int(arrays["rotation"][r]),
                t_s=float(arrays["t_s"][r]), shard=shard, row=int(r)))
    samples.sort(key=lambda s: (s.env_seed, s.shard, s.row))
    return samples


def leaked_into(seeds: Sequence[int], datasets: Sequence[Path], split: str) -> str:
    """'' when none of ``seeds`` is in any split of ``datasets`` (what the models were trained on),
    else how many are and where."""
    for other in datasets:
        seen = {int(x) for info in load_manifest(other).get("splits", {}).values() for x in info.get("seeds", [])}
        leaked = sorted(seen & {int(s) for s in seeds})
        if leaked:
            return f"{len(leaked)} {split} seeds are in {other}: {leaked[:5]}..."
    return ""


def _splits_with_triplets(manifest: dict[str, Any]) -> list[str]:
    return sorted(k for k, v in manifest.get("splits", {}).items() if v.get("triplet_shards"))


def datasets_with_split(dataset_dir: Path, split: str) -> list[Path]:
    """Sibling datasets of ``dataset_dir`` (same parent folder) whose manifest has ``split`` triplets."""
    here = Path(dataset_dir).resolve()
    found = []
    for man in sorted(Path(dataset_dir).parent.glob("*/manifest.json")):
        if man.parent.resolve() == here:
            continue
        try:
            if split in _splits_with_triplets(json.loads(man.read_text())):
                found.append(man.parent)
        except (OSError, ValueError, AttributeError):
            continue
    return found


def missing_split(dataset_dir: Path, manifest: dict[str, Any], split: str) -> str:
    """'' when ``split`` has triplets, else a one-line reason naming the dataset's splits and the fix."""
    has = _splits_with_triplets(manifest)
    if split in has:
        return ""
    others = datasets_with_split(dataset_dir, split)
    fix = (f"{others[0]} has it: --data {others[0]}" if others
           else "build it with ctramp-build-dataset --test-seeds A:B (or generate seeds >= 1000000; "
                "tools/reproduce_models.sh builds data/dataset_test)" if split == "test"
           else "rebuild with ctramp-build-dataset --val-fraction F or --val-seeds A:B" if split == "val"
           else "choose another --split")
    return (f"{dataset_dir}: no {split!r} triplets in this dataset (its splits with triplets: "
            f"{', '.join(has) or 'none'}); {fix}")


def unusable_methods(methods: dict[str, Method], model_dir: Optional[Path]) -> str:
    """'' when every requested method can run and a given --model-dir exists, else why not."""
    if model_dir is not None and not Path(model_dir).is_dir():
        return f"--model-dir {model_dir}: no such directory"
    bad = [m for m in methods.values() if m.status != "ok"]
    if not bad:
        return ""
    return f"{', '.join(m.name for m in bad)} unusable ({bad[0].name}: {bad[0].detail})"


def build_methods(names: Sequence[str], model_dir: Optional[Path],
                  size_m: Optional[float] = None) -> dict[str, Method]:
    """Instantiate each method; learned ones whose weights are absent are marked ``missing``,
    ones trained for another map edge length than ``size_m`` (another preset's data) ``error``."""
    out: dict[str, Method] = {}
    for name in names:
        if name in NON_LEARNED:
            out[name] = Method(name, "ok", "non-learned", NON_LEARNED[name]())
            continue
        if name not in LEARNED_METHODS:
            raise ValueError(f"unknown method {name!r}; choose from {', '.join(ALL_METHODS)}")
        if model_dir is None:
            out[name] = Method(name, "missing", "no --model-dir given")
            continue
        if not Path(model_dir).is_dir():
            out[name] = Method(name, "missing", f"model directory {model_dir} does not exist")
            continue
        try:
            from ctramp_inference.predictor import MapPredictor
        except ModuleNotFoundError as exc:
            out[name] = Method(name, "missing", f"ctramp_inference.predictor unavailable ({exc})")
            continue
        try:
            predictor = MapPredictor.load(model_dir, method=name)
            if size_m is not None and abs(predictor.cfg.size_m - size_m) > 1e-6:
                out[name] = Method(name, "error", f"{model_dir}/{name} is for {predictor.cfg.size_m} m maps, "
                                                  f"the dataset's are {size_m} m")
                continue
            out[name] = Method(name, "ok", str(model_dir), predictor)
        except FileNotFoundError as exc:
            out[name] = Method(name, "missing", f"weights not found: {exc}")
        except Exception as exc:  # reported in the table, never silently dropped
            out[name] = Method(name, "error", f"{type(exc).__name__}: {exc}")
    return out


def _record(result: BenchmarkResult, name: str, k: int, s: Sample, pred: Any, ms: float,
            size_m: float, thresholds: np.ndarray, other: Any = None) -> None:
    """One row; ``other`` is the prediction paired with ``pred`` (a method and its nearest_same_cells),
    whose obstacle calls the both-ground terrain MAE needs."""
    res = size_m / s.input_height.shape[1]
    m = M.compute_metrics(s.input_height, pred, s.gt_height, s.target_height, s.gt_obstacle, resolution_m=res,
                          reference_obstacle=None if other is None else M.predicted_obstacles(other, res))
    result.rows.append({"method": name, "env_seed": s.env_seed, "sample": k, "rotation": s.rotation,
                        "t_s": s.t_s, **m.as_dict(), "predict_ms": ms})
    result.curves[name].append(M.accuracy_information_gain_curve(s.input_height, pred, s.gt_height, thresholds))


def run(samples: Sequence[Sample], methods: dict[str, Method], size_m: float,
        thresholds: np.ndarray = M.DEFAULT_THRESHOLDS, n_panels: int = 3) -> BenchmarkResult:
    """Every method on every sample; each learned method's nearest_same_cells row reuses its
    prediction mask and confidence (predict_ms of that row = the nearest fill alone)."""
    result = BenchmarkResult(list(samples), methods)
    for name, method in methods.items():
        if method.status != "ok":
            continue
        ref = same_cells_name(name) if name in LEARNED_METHODS else None
        result.curves[name], result.predictions[name] = [], []
        if ref:
            result.curves[ref], result.references[ref] = [], name
        for k, s in enumerate(samples):
            t0 = time.perf_counter()
            if isinstance(method.predictor, OraclePredictor):
                pred = method.predictor.predict(s.input_height, s.peer_traj,
                                                target_height=s.target_height,
                                                gt_height=s.gt_height, gt_obstacle=s.gt_obstacle)
            else:
                pred = method.predictor.predict(s.input_height, s.peer_traj)
            ms = (time.perf_counter() - t0) * 1e3
            same = None
            if ref:
                t0 = time.perf_counter()
                same = nearest_on_cells(s.input_height, pred.predicted_mask, size_m, pred.confidence)
                same_ms = (time.perf_counter() - t0) * 1e3
            _record(result, name, k, s, pred, ms, size_m, thresholds, other=same)
            if k < n_panels:
                result.predictions[name].append(pred)
            if ref:
                _record(result, ref, k, s, same, same_ms, size_m, thresholds, other=pred)
    return result
