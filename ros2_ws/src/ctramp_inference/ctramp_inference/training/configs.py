"""Training presets as dataclasses mirrored by config/<name>.yaml (unknown keys are an error).

``cpu``: 128x128 maps, ResNet-18 (base width 32), 4-layer d_model-128 trajectory encoder,
half-width VAEs (16/32/64), dropout 0 — trains every stage on two CPU cores in about 90 min.
``thesis``: 256x256, ResNet-50, DistilBERT-sized encoder (6 layers, d_model 768, 12 heads),
CL lr 1e-6, weight decay 1e-3, batch 16, dropout 0.3, 50 epochs; VAE 32/64/128, latent 64
(thesis 4.2.2, 4.3.2) — for a GPU.
"""
from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass, field
from pathlib import Path

import yaml

from ctramp_inference.models.ensemble import EnsembleSettings
from ctramp_inference.models.map_encoder import MapEncoderConfig
from ctramp_inference.models.trajectory_encoder import TrajectoryEncoderConfig

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"
PRESETS = ("cpu", "cpu_mix", "thesis")


@dataclass
class StageTrainConfig:
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 0.0
    epochs: int = 10
    max_minutes: float = 15.0
    warmup_steps: int = 0
    grad_clip: float = 1.0
    schedule: str = "constant"     # "constant" or "cosine" (to min_lr_frac * lr at max_steps)
    max_steps: int = 0             # stop after this many steps (0: epochs and max_minutes only)
    min_lr_frac: float = 0.05
    val_every_steps: int = 0       # validate (log a row, checkpoint, early-stop) every N steps; 0: per epoch
    val_samples: int = 0           # validate on a fixed evenly spaced subset of the val split (0: all)
    patience: int = 0              # stop after this many validations without a better val loss (0: off)
    calibrate: bool = False        # after training, set decision thresholds on val (training/calibration.py)
    # Speed (fill_residual; bench_train_step.py): neither changes the model or its loss, but both change
    # the float rounding, so a run with them is not bit-identical to one without.
    compile: bool = False          # torch.compile the map networks in place (state_dict unchanged); ~30 s once
    cache_prefill: bool = False    # compute the pre-fill channels once when the split loads (float16 / uint8,
                                   # 128 KB per 128-cell sample) instead of in every batch

    def __post_init__(self) -> None:
        if self.schedule not in ("constant", "cosine"):
            raise ValueError(f"schedule must be 'constant' or 'cosine', got {self.schedule!r}")


@dataclass
class PresetConfig:
    name: str = "cpu"
    map_cells: int = 128
    size_m: float = 30.0
    seed: int = 0
    num_threads: int = 2
    bf16: bool = False
    channels_last: bool = False   # NHWC map networks in training (oneDNN on CPU: ~1.8x faster steps)
    trajectory: TrajectoryEncoderConfig = field(default_factory=TrajectoryEncoderConfig)
    map: MapEncoderConfig = field(default_factory=MapEncoderConfig)
    ctramp_train: StageTrainConfig = field(default_factory=StageTrainConfig)
    random_subtrajectory_prob: float = 0.3
    ensemble: EnsembleSettings = field(default_factory=EnsembleSettings)
    vae_train: StageTrainConfig = field(default_factory=StageTrainConfig)
    # per-method replacements of ``ensemble`` / ``vae_train`` fields, e.g. {fill_residual: {dice_weight: 1}}
    ensemble_overrides: dict = field(default_factory=dict)
    vae_train_overrides: dict = field(default_factory=dict)

    def stage_train(self, stage: str) -> StageTrainConfig:
        """The training settings of one stage: ctramp_train, or vae_train with the method's overrides."""
        if stage == "ctramp":
            return self.ctramp_train
        base = asdict(self.vae_train)
        return dataclass_from_dict(StageTrainConfig, {**base, **self.vae_train_overrides.get(stage, {})},
                                   f"vae_train_overrides.{stage}")

    def to_dict(self) -> dict:
        return asdict(self)


def dataclass_from_dict(cls: type, data: dict, where: str):
    """Build a (nested) config dataclass from a mapping; unknown keys are an error naming the allowed ones.

    Shared by every config loader of the project (this package's presets, ctramp_floorplan's runs).
    """
    if not isinstance(data, dict):
        raise ValueError(f"config {where}: expected a mapping, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ValueError(f"config {where}: unknown keys {unknown} (allowed: {sorted(fields)})")
    kwargs = {}
    for k, v in data.items():
        sub = fields[k].default_factory if fields[k].default_factory is not dataclasses.MISSING else None
        if sub is not None and dataclasses.is_dataclass(sub()) and isinstance(v, dict):
            kwargs[k] = dataclass_from_dict(type(sub()), v, f"{where}.{k}")
        else:
            kwargs[k] = v
    return cls(**kwargs)


def preset_from_dict(data: dict, where: str = "<dict>") -> PresetConfig:
    return dataclass_from_dict(PresetConfig, data, where)


def load_preset(name_or_path: str) -> PresetConfig:
    """'cpu' / 'thesis' (config/<name>.yaml of this package) or a path to a YAML/JSON file."""
    path = Path(name_or_path)
    if not path.is_file():
        path = CONFIG_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"config {name_or_path!r}: no such file and not a preset {PRESETS} in {CONFIG_DIR}")
    data = yaml.safe_load(path.read_text()) or {}
    return preset_from_dict(data, str(path))


def tiny_preset(map_cells: int = 32) -> PresetConfig:
    """A seconds-to-train preset for tests and smoke runs (not for real results)."""
    return preset_from_dict({
        "name": "tiny", "map_cells": map_cells, "num_threads": 2,
        "trajectory": {"d_model": 32, "n_layers": 1, "n_heads": 2, "d_ff": 64, "embed_dim": 16},
        "map": {"depth": 18, "base_width": 8, "embed_dim": 16},
        "ctramp_train": {"batch_size": 8, "lr": 1e-3, "epochs": 2, "max_minutes": 1.0},
        "ensemble": {"widths": [8, 8, 8], "latent_channels": 8},
        "vae_train": {"batch_size": 8, "lr": 1e-3, "epochs": 2, "max_minutes": 1.0},
    }, "tiny")
