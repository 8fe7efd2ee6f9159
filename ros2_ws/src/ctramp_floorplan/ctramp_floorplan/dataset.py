"""The crop data set on disk and as a torch Dataset.

Layout of a data directory (written by ``ctramp-generate-2d``)::

    manifest.json     format_version, config, per split: file, plan seeds / names, crops,
                      skipped plans (with the reason), plan statistics
    train_codes.npy   (N, C, C) uint8 crops (crops.encode); uncompressed, so it is memory-mapped
                      (the paper config's 1.5 M crops are 96 GB)
    train_index.npz   plan (N,) int64 plan seed or index, meta (N, 3) int32 (exploration step,
                      centre row, centre col)

Splits are by plan (seed ranges in the config), so no plan is in two splits.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

FORMAT_VERSION = 1
SPLITS = ("train", "val", "test")


def write_split(out_dir: Path, split: str, codes: np.ndarray, plan: np.ndarray, meta: np.ndarray) -> dict:
    """Write one split; returns its file names for the manifest."""
    files = {"codes": f"{split}_codes.npy", "index": f"{split}_index.npz"}
    tmp = out_dir / f"{split}_codes.tmp.npy"
    np.save(tmp, np.ascontiguousarray(codes, np.uint8))
    tmp.replace(out_dir / files["codes"])
    tmp = out_dir / f"{split}_index.tmp.npz"
    np.savez(tmp, plan=plan.astype(np.int64), meta=meta.astype(np.int32))
    tmp.replace(out_dir / files["index"])
    return files


def load_manifest(data_dir: str | Path) -> dict:
    path = Path(data_dir) / "manifest.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no manifest (make the data set with ctramp-generate-2d)")
    manifest = json.loads(path.read_text())
    if manifest.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{path}: unsupported format_version {manifest.get('format_version')!r}")
    return manifest


def load_split(data_dir: str | Path, split: str) -> dict[str, np.ndarray]:
    """codes (memory-mapped), plan and meta of one split."""
    manifest = load_manifest(data_dir)
    entry = manifest["splits"].get(split)
    if entry is None or "files" not in entry:
        raise KeyError(f"{data_dir}: no crops for split {split!r} (has {sorted(manifest['splits'])})")
    out = {"codes": np.load(Path(data_dir) / entry["files"]["codes"], mmap_mode="r")}
    with np.load(Path(data_dir) / entry["files"]["index"]) as z:
        out.update(plan=z["plan"], meta=z["meta"])
    return out


def dihedral(a: np.ndarray, k: int) -> np.ndarray:
    """One of the 8 symmetries of the square: rotate by (k % 4) * 90 deg, mirror if k >= 4."""
    a = np.rot90(a, k % 4, axes=(-2, -1))
    return a[..., ::-1] if k >= 4 else a


class CropDataset(Dataset):
    """Crops of one split as uint8 code tensors; ``augment`` draws a dihedral symmetry per item."""

    def __init__(self, codes: np.ndarray, augment: bool = False, seed: int = 0) -> None:
        self.codes = codes
        self.augment = augment
        self.rng = np.random.default_rng(seed)

    @classmethod
    def from_dir(cls, data_dir: str | Path, split: str, augment: bool = False, seed: int = 0,
                 limit: int | None = None) -> CropDataset:
        codes = load_split(data_dir, split)["codes"]
        return cls(codes[:limit] if limit else codes, augment, seed)

    def __len__(self) -> int:
        return int(self.codes.shape[0])

    def __getitem__(self, i: int) -> torch.Tensor:
        c = self.codes[i]
        if self.augment:
            c = dihedral(c, int(self.rng.integers(8)))
        return torch.from_numpy(np.array(c, dtype=np.uint8))  # (C, C) uint8, a writable copy
