"""The retrieval page's pool of maps, read from a dataset directory (no rclpy).

Any directory in the shard format of docs/dataset_format.md works: one built by
``ctramp-viewer-pool`` in seconds, or a test set built from simulator bags by
``ctramp-build-dataset``. The pool is the split's pairs that are not sub-trajectories,
cut to ``pool_size`` with the same seeded choice as ``ctramp-eval-retrieval``
(ctramp_inference.benchmark.retrieval.fixed_pool), so both see the same maps.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SPLIT_PREFERENCE = ("test", "val", "train")


class PoolError(ValueError):
    """The directory holds no usable pool; the message says what to do."""


@dataclass
class MapPool:
    heights: np.ndarray             # (N, C, C) float32 [m], NaN unknown, at the model's C
    trajectories: list[np.ndarray]  # N x (n_i, 2) float32 x, y [m]: the trajectory each map came with
    env_seeds: np.ndarray           # (N,) int64
    size_m: float
    description: str

    def __len__(self) -> int:
        return int(self.heights.shape[0])


def _fixed_pool(n_available: int, pool_size: int, seed: int) -> np.ndarray:
    from ctramp_inference.benchmark.retrieval import fixed_pool

    return fixed_pool(n_available, pool_size, seed)


def load_pool(data_dir: str | Path, cells: int, pool_size: int = 1000, seed: int = 0,
              split: str | None = None) -> MapPool:
    """The pool of data_dir, resampled to ``cells`` per edge."""
    data_dir = Path(data_dir)
    manifest_path = data_dir / "manifest.json"
    if not manifest_path.is_file():
        raise PoolError(f"{data_dir} holds no pool (no manifest.json); build one in seconds with "
                        f"`ctramp-viewer-pool --out {data_dir}` or point --data at a dataset directory")
    manifest = json.loads(manifest_path.read_text())
    splits = manifest.get("splits", {})
    names = [split] if split else [s for s in SPLIT_PREFERENCE if splits.get(s, {}).get("pair_shards")]
    if not names or not splits.get(names[0], {}).get("pair_shards"):
        raise PoolError(f"{manifest_path}: no pair shards in split {split or 'test/val/train'}")
    name = names[0]
    heights, trajs, seeds = [], [], []
    for shard in splits[name]["pair_shards"]:
        with np.load(data_dir / shard) as z:
            keep = ~z["is_subtrajectory"].astype(bool)
            h, t, n, s = z["height"][keep], z["traj"][keep], z["traj_len"][keep], z["env_seed"][keep]
        heights.append(h)
        trajs.extend(t[k, :int(n[k])].astype(np.float32) for k in range(len(n)))
        seeds.append(s)
    all_heights = np.concatenate(heights)
    idx = _fixed_pool(len(all_heights), pool_size, seed)
    chosen = all_heights[idx].astype(np.float32)
    if chosen.shape[-1] != cells:
        from ctramp_inference.models.inputs import resample_height

        chosen = np.stack([resample_height(m, cells) for m in chosen])
    size_m = float(manifest.get("size_m", 30.0))
    description = (f"{len(idx)} maps of split '{name}' in {data_dir} "
                   f"({manifest.get('generator_version', 'unknown generator')})")
    return MapPool(chosen, [trajs[k] for k in idx], np.concatenate(seeds)[idx], size_m, description)
