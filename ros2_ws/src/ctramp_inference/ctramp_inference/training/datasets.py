"""Torch Datasets over the npz shards of docs/dataset_format.md, and a synthetic shard writer.

``TripletDataset`` (map completion) and ``PairDataset`` (CTrAMP pairs) load a split's shards
into memory at the model's map size (``cells``; the cpu preset uses 128 from 256 data, a mean
over known cells, see models/inputs.resample_height) and tokenize trajectories once.
``PairDataset(random_subtrajectory_prob=p)`` replaces a trajectory by a random contiguous
sub-trajectory (>= ``min_subtrajectory_frac`` of its points) on the fly, paired with the same
map (thesis 4.3.1).

``write_synthetic_dataset`` writes a small dataset in the exact shard format for tests and
development: smooth terrain 0-0.3 m plus blob obstacles +0.7 m, random-walk trajectories, a
robot's observed cells = cells within ``sensor_range_m`` of its trajectory.
"""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset
from tqdm import tqdm

from ctramp_inference.models.inputs import rasterize_trajectory, resample_height, resample_mask
from ctramp_inference.models.prefill import (CACHED_FLAG_CHANNELS, CACHED_FLOAT_CHANNELS, pack_prefill,
                                             prefill_channels, unpack_prefill)
from ctramp_inference.tokenizer import tokenize

SPLITS = ("train", "val", "test")


def load_manifest(dataset_dir: str | Path) -> dict:
    path = Path(dataset_dir) / "manifest.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: dataset manifest not found (build it with ctramp-build-dataset)")
    manifest = json.loads(path.read_text())
    if manifest.get("format_version") != 1:
        raise ValueError(f"{path}: unsupported format_version {manifest.get('format_version')!r}")
    return manifest


def _load_shards(dataset_dir: Path, shard_names: list[str], keys: tuple[str, ...],
                 limit: int | None = None) -> dict[str, np.ndarray]:
    """Concatenated arrays of the shards, in order; with ``limit``, only the shards that cover it."""
    parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    rows = 0
    for name in shard_names:
        if limit is not None and rows >= limit:
            break
        with np.load(dataset_dir / name) as z:
            missing = [k for k in keys if k not in z.files]
            if missing:
                raise ValueError(f"{dataset_dir / name}: shard lacks arrays {missing}")
            for k in keys:
                parts[k].append(z[k])
            rows += parts[keys[0]][-1].shape[0]
    return {k: (np.concatenate(v) if v else np.zeros((0,))) for k, v in parts.items()}


def _resample_stack(maps: np.ndarray, cells: int) -> np.ndarray:
    if maps.shape[0] == 0 or maps.shape[-1] == cells:
        return maps.astype(np.float16, copy=False)
    return np.stack([resample_height(m.astype(np.float32), cells) for m in maps]).astype(np.float16)


def _tokenize_all(traj: np.ndarray, lengths: np.ndarray, size_m: float) -> tuple[np.ndarray, np.ndarray]:
    toks = [tokenize(traj[b, :int(lengths[b])], size_m) for b in range(traj.shape[0])]
    if not toks:
        return np.zeros((0, 250), np.int64), np.zeros((0, 250), np.int64)
    return np.stack([t for t, _ in toks]), np.stack([m for _, m in toks])


def open_split(dataset_dir: Path, split: str, cells: int | None) -> tuple[float, int, dict]:
    """(size_m, cells, the split's manifest entry); ValueError when the split is absent."""
    manifest = load_manifest(dataset_dir)
    info = manifest["splits"].get(split)
    if info is None:
        raise ValueError(f"{dataset_dir}: split {split!r} not in manifest")
    return float(manifest["size_m"]), int(cells or manifest["map_cells"]), info


def evenly_spaced_subset(ds: Dataset, n: int) -> Dataset:
    """A fixed, evenly spaced subset of ``n`` samples (the whole dataset when n <= 0 or n >= len)."""
    if n <= 0 or n >= len(ds):
        return ds
    return torch.utils.data.Subset(ds, np.linspace(0, len(ds) - 1, n).round().astype(int).tolist())


class TripletDataset(Dataset):
    """Items: input_height, target_height, gt_height (S, S) float32 NaN unknown [m], gt_obstacle
    (S, S) float32, tokens, attention_mask (250,) int64, raster (S, S) float32 (rasterized peer
    trajectory), and with ``prefill`` the fill_residual input ``prefill`` (7, S, S) (models/prefill.py).

    With ``cache_prefill`` the pre-fills are computed once, when the split loads (``prefill_channels``
    then ``pack_prefill``: 128 KB per 128 x 128 sample, 7 GB for 56,000, 80 s), not per batch: their
    distance transforms were 12 % of a training step (benchmarks/bench_train_step.py). float16
    rounds the continuous channels (1e-3 relative), so the cached inputs are close to, not
    bit-identical with, the per-item float32 ones the shipped weights were trained on."""

    KEYS = ("input_height", "target_height", "gt_height", "gt_obstacle", "peer_traj", "peer_traj_len")

    def __init__(self, dataset_dir: str | Path, split: str, cells: int | None = None,
                 limit: int | None = None, prefill: bool = False, obstacle_threshold_m: float = 0.5,
                 cache_prefill: bool = False) -> None:
        dataset_dir = Path(dataset_dir)
        self.size_m, self.cells, info = open_split(dataset_dir, split, cells)
        self.prefill, self.obstacle_threshold_m = prefill, obstacle_threshold_m
        data = _load_shards(dataset_dir, info["triplet_shards"], self.KEYS, limit)
        n = data["input_height"].shape[0] if limit is None else min(limit, data["input_height"].shape[0])
        self.input_height = _resample_stack(data["input_height"][:n], self.cells)
        self.target_height = _resample_stack(data["target_height"][:n], self.cells)
        self.gt_height = _resample_stack(data["gt_height"][:n], self.cells)
        self.gt_obstacle = np.stack([resample_mask(m, self.cells) for m in data["gt_obstacle"][:n]]) \
            if n else np.zeros((0, self.cells, self.cells), np.uint8)
        self.peer_traj = data["peer_traj"][:n]
        self.peer_traj_len = data["peer_traj_len"][:n]
        self.tokens, self.attention_mask = _tokenize_all(self.peer_traj, self.peer_traj_len, self.size_m)
        self._prefill_floats = self._prefill_flags = None
        del data   # the shards' arrays, before the pre-fill cache takes their place
        if prefill and cache_prefill:
            self._cache_prefill(f"{dataset_dir.name}/{split}")

    def _cache_prefill(self, name: str) -> None:
        n, s = len(self), self.cells
        self._prefill_floats = np.empty((n, len(CACHED_FLOAT_CHANNELS), s, s), np.float16)
        self._prefill_flags = np.empty((n, len(CACHED_FLAG_CHANNELS), s, s), np.uint8)
        for i in tqdm(range(n), desc=f"pre-fills {name}", mininterval=10.0, disable=n < 2000):
            channels = prefill_channels(self.input_height[i].astype(np.float32), self._trajectory(i),
                                        self.size_m, self.obstacle_threshold_m)
            self._prefill_floats[i], self._prefill_flags[i] = pack_prefill(channels)

    def _trajectory(self, i: int) -> np.ndarray:
        return self.peer_traj[i, :int(self.peer_traj_len[i])]

    def __len__(self) -> int:
        return self.input_height.shape[0]

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        traj = self._trajectory(i)
        height = self.input_height[i].astype(np.float32)
        item = {
            "input_height": torch.from_numpy(height),
            "target_height": torch.from_numpy(self.target_height[i].astype(np.float32)),
            "gt_height": torch.from_numpy(self.gt_height[i].astype(np.float32)),
            "gt_obstacle": torch.from_numpy(self.gt_obstacle[i].astype(np.float32)),
            "tokens": torch.from_numpy(self.tokens[i]),
            "attention_mask": torch.from_numpy(self.attention_mask[i]),
            "raster": torch.from_numpy(rasterize_trajectory(traj, self.cells, self.size_m)),
        }
        if self.prefill and self._prefill_floats is not None:
            item["prefill"] = torch.from_numpy(unpack_prefill(height, self._prefill_floats[i], self._prefill_flags[i]))
        elif self.prefill:
            item["prefill"] = torch.from_numpy(prefill_channels(height, traj, self.size_m, self.obstacle_threshold_m))
        return item


class PairDataset(Dataset):
    """Items: tokens, attention_mask (250,) int64, height (S, S) float32 NaN unknown [m]."""

    KEYS = ("traj", "traj_len", "height", "is_subtrajectory")

    def __init__(self, dataset_dir: str | Path, split: str, cells: int | None = None,
                 random_subtrajectory_prob: float = 0.0, min_subtrajectory_frac: float = 0.5,
                 include_subtrajectories: bool = True, limit: int | None = None, seed: int = 0) -> None:
        dataset_dir = Path(dataset_dir)
        self.size_m, self.cells, info = open_split(dataset_dir, split, cells)
        if not info.get("pair_shards"):
            raise ValueError(f"{dataset_dir}: split {split!r} has no pair shards (CTrAMP needs pairs)")
        data = _load_shards(dataset_dir, info["pair_shards"], self.KEYS)
        keep = np.ones(data["traj_len"].shape[0], dtype=bool)
        if not include_subtrajectories:
            keep &= ~data["is_subtrajectory"].astype(bool)
        idx = np.flatnonzero(keep)[:limit]
        self.traj = data["traj"][idx]
        self.traj_len = data["traj_len"][idx]
        self.height = _resample_stack(data["height"][idx], self.cells)
        self.is_subtrajectory = data["is_subtrajectory"][idx].astype(bool)
        self.tokens, self.attention_mask = _tokenize_all(self.traj, self.traj_len, self.size_m)
        self.random_subtrajectory_prob = random_subtrajectory_prob
        self.min_subtrajectory_frac = min_subtrajectory_frac
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.traj.shape[0]

    def _random_subtrajectory(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        n = int(self.traj_len[i])
        m = int(self.rng.integers(max(2, int(np.ceil(n * self.min_subtrajectory_frac))), n + 1)) if n > 2 else n
        start = int(self.rng.integers(0, n - m + 1))
        return tokenize(self.traj[i, start:start + m], self.size_m)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        if self.random_subtrajectory_prob > 0 and self.rng.random() < self.random_subtrajectory_prob:
            tokens, mask = self._random_subtrajectory(i)
        else:
            tokens, mask = self.tokens[i], self.attention_mask[i]
        return {"tokens": torch.from_numpy(np.asarray(tokens)),
                "attention_mask": torch.from_numpy(np.asarray(mask)),
                "height": torch.from_numpy(self.height[i].astype(np.float32))}


# ----------------------------------------------------------------------------- synthetic data

def _synthetic_terrain(rng: np.random.Generator, cells: int, size_m: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    coarse = rng.normal(size=(max(4, cells // 16),) * 2).astype(np.float32)
    field = cv2.resize(coarse, (cells, cells), interpolation=cv2.INTER_CUBIC)
    field = (field - field.min()) / max(float(np.ptp(field)), 1e-6) * 0.3
    obstacle = np.zeros((cells, cells), np.uint8)
    res = size_m / cells
    for _ in range(int(rng.integers(4, 9))):
        centre = rng.uniform(3.0, size_m - 3.0, size=2) / res
        axes = rng.uniform(0.6, 1.8, size=2) / res
        cv2.ellipse(obstacle, (int(centre[0]), int(centre[1])), (int(axes[0]), int(axes[1])),
                    float(rng.uniform(0, 180)), 0, 360, 1, thickness=-1)
    height = field + 0.7 * obstacle
    return height.astype(np.float32), obstacle


def _random_walk(rng: np.random.Generator, obstacle: np.ndarray, size_m: float, n_steps: int,
                 step_m: float = 0.3) -> np.ndarray:
    cells = obstacle.shape[0]
    res = size_m / cells

    def blocked(p: np.ndarray) -> bool:
        if not (1.0 <= p[0] <= size_m - 1.0 and 1.0 <= p[1] <= size_m - 1.0):
            return True
        return bool(obstacle[int(p[1] / res), int(p[0] / res)])

    p = rng.uniform(2.0, size_m - 2.0, size=2)
    for _ in range(100):
        if not blocked(p):
            break
        p = rng.uniform(2.0, size_m - 2.0, size=2)
    heading = rng.uniform(0, 2 * np.pi)
    pts = [p.copy()]
    for _ in range(n_steps - 1):
        heading += rng.normal(0.0, 0.25)
        for _ in range(8):
            q = p + step_m * np.array([np.cos(heading), np.sin(heading)])
            if not blocked(q):
                break
            heading += rng.uniform(np.pi / 2, 3 * np.pi / 2)
        else:
            q = p
        p = q
        pts.append(p.copy())
    return np.asarray(pts, dtype=np.float32)


def _observed(traj: np.ndarray, cells: int, size_m: float, sensor_range_m: float) -> np.ndarray:
    raster = rasterize_trajectory(traj, cells, size_m).astype(np.uint8)
    dist = cv2.distanceTransform((1 - raster).astype(np.uint8), cv2.DIST_L2, 5) * (size_m / cells)
    return dist <= sensor_range_m


def _pad_traj(traj: np.ndarray, length: int) -> np.ndarray:
    out = np.full((length, 2), np.nan, np.float32)
    out[:min(length, traj.shape[0])] = traj[:length]
    return out


def write_synthetic_dataset(out_dir: str | Path, n: int, cells: int = 64, seed: int = 0,
                            size_m: float = 30.0, max_steps: int = 300, sensor_range_m: float = 5.0,
                            val_frac: float = 0.15, test_frac: float = 0.15) -> dict:
    """Write ``n`` synthetic environments (one triplet, three pairs each) in the shard format.

    Environments are split by seed into train/val/test (each at least one when n >= 3).
    Returns the manifest.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    n_val = max(1, int(round(n * val_frac))) if n >= 3 else 0
    n_test = max(1, int(round(n * test_frac))) if n >= 3 else 0
    seeds = [seed * 100_000 + k for k in range(n)]
    split_seeds = {"train": seeds[:n - n_val - n_test], "val": seeds[n - n_val - n_test:n - n_test],
                   "test": seeds[n - n_test:]}
    manifest = {"format_version": 1, "generator_version": "synthetic-1", "map_cells": cells, "size_m": size_m,
                "resolution_m": size_m / cells, "splits": {}, "rotations": [0], "masking": False,
                "synthetic": True}
    for split, env_seeds in split_seeds.items():
        trip = {k: [] for k in ("input_height", "target_height", "gt_height", "gt_obstacle", "peer_traj",
                                "peer_traj_len", "env_seed", "rotation", "t_s", "observer", "peer")}
        pair = {k: [] for k in ("traj", "traj_len", "height", "env_seed", "rotation", "is_subtrajectory")}
        for env_seed in env_seeds:
            rng = np.random.default_rng(env_seed)
            gt, obstacle = _synthetic_terrain(rng, cells, size_m)
            walks = [_random_walk(rng, obstacle, size_m, int(rng.integers(max_steps // 4, max_steps + 1)))
                     for _ in range(2)]
            seen = [_observed(w, cells, size_m, sensor_range_m) for w in walks]
            observer_map = np.where(seen[0], gt, np.nan)
            peer_map = np.where(seen[1], gt, np.nan)
            target = np.where(seen[0] | seen[1], gt, np.nan)
            trip["input_height"].append(observer_map.astype(np.float16))
            trip["target_height"].append(target.astype(np.float16))
            trip["gt_height"].append(gt.astype(np.float16))
            trip["gt_obstacle"].append(obstacle)
            trip["peer_traj"].append(_pad_traj(walks[1], max_steps))
            trip["peer_traj_len"].append(walks[1].shape[0])
            trip["env_seed"].append(env_seed)
            trip["rotation"].append(0)
            trip["t_s"].append(walks[1].shape[0] * 0.3)
            trip["observer"].append(1)
            trip["peer"].append(2)
            half = walks[1][: max(2, walks[1].shape[0] // 2)]
            for traj, hmap, sub in ((walks[0], observer_map, False), (walks[1], peer_map, False),
                                    (half, peer_map, True)):
                pair["traj"].append(_pad_traj(traj, max_steps))
                pair["traj_len"].append(traj.shape[0])
                pair["height"].append(hmap.astype(np.float16))
                pair["env_seed"].append(env_seed)
                pair["rotation"].append(0)
                pair["is_subtrajectory"].append(sub)
        dtypes = {"peer_traj_len": np.int32, "traj_len": np.int32, "env_seed": np.int64, "rotation": np.int8,
                  "t_s": np.float32, "observer": np.int8, "peer": np.int8, "is_subtrajectory": bool,
                  "gt_obstacle": np.uint8}
        info = {"seeds": env_seeds, "triplet_shards": [], "pair_shards": [], "n_triplets": len(env_seeds),
                "n_pairs": 3 * len(env_seeds)}
        if env_seeds:
            for name, arrays in ((f"triplets_{split}_0000.npz", trip), (f"pairs_{split}_0000.npz", pair)):
                np.savez(out_dir / name, **{k: np.asarray(v, dtype=dtypes.get(k)) for k, v in arrays.items()})
            info["triplet_shards"] = [f"triplets_{split}_0000.npz"]
            info["pair_shards"] = [f"pairs_{split}_0000.npz"]
        manifest["splits"][split] = info
    (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest
