"""Weights as safetensors + model config as JSON; loading errors that name the file and the fault.

Nothing pickled: state dicts are written with ``safetensors.torch.save_file`` and read with
``load_file``; configs are plain JSON, so a consumer rebuilds a model from files alone.
"""
from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from torch import nn


class ModelLoadError(RuntimeError):
    """A model file is missing, unreadable, truncated or does not match the model."""


class ModelFileNotFoundError(ModelLoadError, FileNotFoundError):
    """A model file is missing (also a FileNotFoundError, so callers can treat it as 'not trained')."""


def save_weights(module: nn.Module, path: str | Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in module.state_dict().items()}
    tmp = path.with_suffix(path.suffix + ".tmp")
    save_file(state, str(tmp))
    tmp.replace(path)


def save_json(obj: dict, path: str | Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")


def load_json(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise ModelFileNotFoundError(f"{path}: model config file not found")
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ModelLoadError(f"{path}: cannot parse model config JSON ({exc})") from exc


def read_state_dict(path: str | Path) -> dict[str, torch.Tensor]:
    path = Path(path)
    if not path.is_file():
        raise ModelFileNotFoundError(f"{path}: weights file not found")
    try:
        return load_file(str(path), device="cpu")
    except (SafetensorError, OSError, ValueError) as exc:
        raise ModelLoadError(f"{path}: cannot read safetensors weights, the file is truncated or "
                             f"corrupt ({exc})") from exc


def load_weights_into(module: nn.Module, path: str | Path, max_listed: int = 5) -> None:
    """Load ``path`` into ``module`` strictly; mismatches raise ModelLoadError listing keys."""
    state = read_state_dict(path)
    expected = module.state_dict()
    missing = [k for k in expected if k not in state]
    unexpected = [k for k in state if k not in expected]
    shape_bad = [f"{k}: file {tuple(state[k].shape)} vs model {tuple(expected[k].shape)}"
                 for k in expected if k in state and state[k].shape != expected[k].shape]
    problems = []
    if shape_bad:
        problems.append(f"{len(shape_bad)} shape mismatches, first: {'; '.join(shape_bad[:max_listed])}")
    if missing:
        problems.append(f"{len(missing)} missing keys, first: {', '.join(missing[:max_listed])}")
    if unexpected:
        problems.append(f"{len(unexpected)} unexpected keys, first: {', '.join(unexpected[:max_listed])}")
    if problems:
        raise ModelLoadError(f"{path}: weights do not match the model config ({' | '.join(problems)})")
    module.load_state_dict(state, strict=True)
