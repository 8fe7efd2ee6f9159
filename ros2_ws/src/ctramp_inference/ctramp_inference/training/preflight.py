"""Checks ctramp-train runs before building any model, so bad input is one line, not a traceback.

Each failure names the path that is wrong and the flag (or command) that fixes it.
"""
from __future__ import annotations

import json
from pathlib import Path

import torch

from ctramp_inference.training.configs import PresetConfig

# The preset parts that fix a model's tensor shapes; the others (budgets, lr) may change on --resume.
ARCHITECTURE_KEYS = ("map_cells", "trajectory", "map", "ensemble")
_FIX = {
    "train": "generate more environments and rebuild with ctramp-build-dataset",
    "val": "rebuild with ctramp-build-dataset --val-fraction F or --val-seeds A:B (needs >= 2 non-test environments)",
}


class RunInputError(ValueError):
    """A dataset, run directory or model directory that this run cannot use."""


def check_dataset(data_dir: Path, stages: tuple[str, ...]) -> None:
    """The manifest exists and train/val hold the sample kind every requested stage needs."""
    path = data_dir / "manifest.json"
    if not path.is_file():
        raise RunInputError(f"{path}: no dataset manifest (build it with ctramp-build-dataset --out {data_dir})")
    try:
        splits = json.loads(path.read_text())["splits"]
    except (ValueError, KeyError) as exc:
        raise RunInputError(f"{path}: not a ctramp-build-dataset manifest ({exc})") from exc
    for stage in stages:
        kind = "pair" if stage == "ctramp" else "triplet"
        for split in ("train", "val"):
            info = splits.get(split) or {}
            if not info.get(f"{kind}_shards"):
                raise RunInputError(f"{data_dir}: split {split!r} has no {kind}s (stage {stage} needs them); "
                                    f"{_FIX[split]}")


def _architecture(cfg: dict) -> dict:
    return {k: cfg.get(k) for k in ARCHITECTURE_KEYS}


def check_run_dir(out_dir: Path, stages: tuple[str, ...], preset: PresetConfig, resume: bool) -> None:
    """--resume checkpoints and a CTrAMP reused by vae_cl must come from the same architecture."""
    if resume:
        for stage in stages:
            ckpt = out_dir / stage / "checkpoint.pt"
            if not ckpt.is_file():
                continue
            try:
                cfg = torch.load(ckpt, map_location="cpu", weights_only=True).get("config", {})
            except Exception as exc:  # truncated / foreign file: same one-line treatment
                raise RunInputError(f"{ckpt}: unreadable checkpoint ({type(exc).__name__}); "
                                    "drop --resume or use another --out") from exc
            if _architecture(cfg) != _architecture(preset.to_dict()):
                raise RunInputError(f"{ckpt}: trained with preset {cfg.get('name')!r}, a different architecture "
                                    f"than {preset.name!r}; drop --resume or use another --out")
    if "vae_cl" in stages and "ctramp" not in stages:
        meta = out_dir / "models" / "ctramp.json"
        if not meta.is_file():
            raise RunInputError(f"{meta}: stage vae_cl needs a trained CTrAMP; run --stage ctramp first")
        try:
            traj = json.loads(meta.read_text())["config"]["trajectory"]
        except (ValueError, KeyError, TypeError) as exc:
            raise RunInputError(f"{meta}: not a CTrAMP model config ({exc})") from exc
        if traj != preset.to_dict()["trajectory"]:
            raise RunInputError(f"{meta}: CTrAMP of another preset (trajectory encoder differs from "
                                f"{preset.name!r}); train --stage ctramp with this --config or use its --out")
