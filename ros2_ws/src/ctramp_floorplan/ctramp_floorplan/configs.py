"""Run configuration as dataclasses mirrored by config/<name>.yaml (unknown keys are an error).

One file sizes everything a run does: the plan generator, exploration, the crop data set, the
network and its training. ``paper`` is Shrestha et al.'s setup (anchors.md); ``cpu`` is sized
for this 2-core machine (data generation ~17 min here; a 60-minute training budget).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import yaml

from ctramp_floorplan.exploration import ExplorationConfig
from ctramp_inference.training.configs import dataclass_from_dict
from ctramp_floorplan.generator import GeneratorConfig

CONFIG_DIR = Path(__file__).resolve().parents[1] / "config"
PRESETS = ("cpu", "paper")


@dataclass
class DataConfig:
    crop_cells: int = 256                 # the network input, cells a side
    target_cells: int = 80                # the centred prediction mask, cells a side
    crops_per_plan: int = 25
    min_unknown_fraction: float = 0.25    # of the target's building cells, unknown in the input
    min_building_fraction: float = 0.3    # of the target's cells, inside the building
    train_plans: list[int] = field(default_factory=lambda: [0, 240])          # seeds [start, stop)
    val_plans: list[int] = field(default_factory=lambda: [100_000, 100_012])
    test_plans: list[int] = field(default_factory=lambda: [200_000, 200_030])


@dataclass
class ModelConfig:
    widths: list[int] = field(default_factory=lambda: [32, 64, 128])
    latent_channels: int = 20             # latent (20, crop / 16, crop / 16): 16 x 16 x 20 at 256
    latent_coords: bool = False           # x/y channels on the latent (ours; not in the paper)


@dataclass
class TrainConfig:
    batch_size: int = 32
    optimizer: str = "adam"               # adam (L2 weight decay, as the paper's PyTorch code) | adamw
    lr: float = 1.0e-3
    weight_decay: float = 5.0e-3
    epochs: int = 10
    max_minutes: float = 600.0            # wall-clock budget; stops mid-epoch, that epoch counts
    bce_weight: float = 0.99              # loss = bce_weight * BCE(target region) + kl_weight * KL
    kl_weight: float = 0.01
    obstacle_pos_weight: float = 1.0      # BCE weight of obstacle cells (1 = the paper's plain BCE; thesis: 3)
    init_from: str = ""                   # model dir (save_model) whose weights start the run: fine-tune
    augment: str = "dihedral"             # dihedral (4 rotations x mirror, on the fly) | none
    grad_clip: float = 0.0
    threshold: float = 0.5                # obstacle if sigmoid(logit) > threshold
    bf16: bool = False                    # bfloat16 autocast (CPU AMX / GPU)
    num_threads: int = 2
    val_max_crops: int = 1000


@dataclass
class RunConfig:
    name: str = "cpu"
    seed: int = 0
    generator: GeneratorConfig = field(default_factory=GeneratorConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict:
        return asdict(self)


def config_from_dict(data: dict, where: str = "<dict>") -> RunConfig:
    cfg = dataclass_from_dict(RunConfig, data, where)
    d, t = cfg.data, cfg.train
    down = 2 ** (len(cfg.model.widths) + 1)
    if d.crop_cells % down or not 0 < d.target_cells <= d.crop_cells:
        raise ValueError(f"config {where}: crop_cells {d.crop_cells} must be a multiple of {down} "
                         f"and hold target_cells {d.target_cells}")
    if t.optimizer not in ("adam", "adamw") or t.augment not in ("dihedral", "none"):
        raise ValueError(f"config {where}: optimizer must be adam|adamw and augment dihedral|none")
    if t.obstacle_pos_weight <= 0:
        raise ValueError(f"config {where}: train.obstacle_pos_weight must be > 0, got {t.obstacle_pos_weight}")
    for name in ("train_plans", "val_plans", "test_plans"):
        lo, hi = getattr(d, name)
        if hi <= lo:
            raise ValueError(f"config {where}: data.{name} [{lo}, {hi}) is empty")
    ranges = sorted((tuple(getattr(d, n)), n) for n in ("train_plans", "val_plans", "test_plans"))
    for (a, na), (b, nb) in zip(ranges[:-1], ranges[1:]):
        if b[0] < a[1]:
            raise ValueError(f"config {where}: plan seeds of {na} and {nb} overlap")
    return cfg


def load_config(name_or_path: str | Path) -> RunConfig:
    """'cpu' / 'paper' (config/<name>.yaml of this package) or a path to a YAML file."""
    path = Path(name_or_path)
    if not path.is_file():
        path = CONFIG_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"config {name_or_path!r}: no such file and not a preset {PRESETS} in {CONFIG_DIR}")
    return config_from_dict(yaml.safe_load(path.read_text()) or {}, str(path))


def tiny_config(crop_cells: int = 64, target_cells: int = 20) -> RunConfig:
    """A seconds-to-run configuration for tests and smoke runs (not for real results)."""
    return config_from_dict({
        "name": "tiny",
        "generator": {"width_m": [14.0, 18.0], "depth_m": [10.0, 12.0], "cross_corridors": [0, 1],
                      "resolution_m": 0.2},
        "exploration": {"lidar": {"beams": 180, "range_m": 5.0}, "max_steps": 12},
        "data": {"crop_cells": crop_cells, "target_cells": target_cells, "crops_per_plan": 6,
                 "train_plans": [0, 4], "val_plans": [10, 11], "test_plans": [20, 22]},
        "model": {"widths": [4, 8, 8], "latent_channels": 4},
        "train": {"batch_size": 8, "epochs": 1, "max_minutes": 1.0},
    }, "tiny")
