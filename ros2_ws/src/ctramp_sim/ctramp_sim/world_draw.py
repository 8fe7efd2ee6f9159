"""Randomised worlds and sensors: a spec of ranges, and the seeded draw of one episode's world.

    spec = RandomizationSpec.from_groups(["terrain", "lidar"])       # default ranges of those groups
    spec = RandomizationSpec.from_yaml("world.yaml")                   # or ranges from a file
    draw = draw_world(seed, spec)          # WorldDraw: deterministic per (seed, spec), JSON-able
    draw.terrain_config(TerrainConfig(cells=256))   draw.lidar_config(rate_hz=2.0)   draw.jackal_spec()

A group that is not randomised keeps today's world (the WorldDraw defaults: the thesis's terrain,
the 16-ring LiDAR at 0.29 m, cruise at 1 m/s). Each group draws from its own random stream,
SeedSequence([seed, DRAW_STREAM, group]), apart from the streams of the terrain and the episode,
so randomising one group does not change another's draw. Floats are rounded (ROUND_DIGITS) before
use, so the recorded draw is exactly the world that was simulated.

The YAML file holds the groups to randomise, each with ranges ([low, high]), fixed values or
choices (lists of names or ring counts); a missing key takes DEFAULT_RANGES' value, an unknown
key or a value out of world_options.LIMITS is an error naming it::

    terrain:   {families: [hills, terraces], relief_m: [0.1, 0.6], dem_files: [survey.npy]}
    obstacles: {kinds: [walls, crates, rocks], kinds_per_world: [1, 2], density: [0.05, 0.25],
                height_m: [0.4, 1.5]}
    lidar:     {rings: [32, 64], vertical_fov_deg: 40, mount_height_m: [0.3, 1.0],
                mount_pitch_deg: [0, 10], range_m: [8, 25], noise_sigma_m: [0, 0.03], dropout: [0, 0.1]}
    speed:     {speed_mps: [0.5, 1.5]}

Dem files (terrain.dem_files) add the family "dem" to the families drawn from.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ctramp_sim.jackal import JackalSpec, jackal_with_lidar_height
from ctramp_sim.lidar import LidarConfig
from ctramp_sim.terrain import TerrainConfig
from ctramp_sim.world_options import (DEFAULT_LIDAR_HEIGHT_M, LIDAR_RINGS, OBSTACLE_KINDS, TERRAIN_FAMILIES,
                                      OptionError, check_names, check_range)

GROUPS = ("terrain", "obstacles", "lidar", "speed")
DRAW_STREAM = 0x57A7E   # keeps the draw's random streams apart from the terrain's and the episode's
ROUND_DIGITS = 4

# group -> key -> default range (low, high) or choices (tuple of names / ring counts)
DEFAULT_RANGES: dict[str, dict[str, Any]] = {
    "terrain": {"families": ("diamond_square", "hills", "ridged", "terraces"), "relief_m": (0.1, 0.6),
                "dem_files": ()},
    "obstacles": {"kinds": OBSTACLE_KINDS, "kinds_per_world": (1, 3), "density": (0.05, 0.25),
                  "height_m": (0.4, 1.5)},
    "lidar": {"rings": LIDAR_RINGS, "vertical_fov_deg": (25.0, 45.0), "mount_height_m": (0.3, 1.0),
              "mount_pitch_deg": (0.0, 10.0), "range_m": (8.0, 25.0), "noise_sigma_m": (0.0, 0.03),
              "dropout": (0.0, 0.15)},
    "speed": {"speed_mps": (0.5, 1.5)},
}
# the range keys' options in world_options.LIMITS
_OPTION = {"relief_m": "relief_m", "density": "obstacle_density", "height_m": "obstacle_height_m",
           "vertical_fov_deg": "lidar_vertical_fov_deg", "mount_height_m": "lidar_mount_height_m",
           "mount_pitch_deg": "lidar_mount_pitch_deg", "range_m": "lidar_range_m",
           "noise_sigma_m": "lidar_noise_sigma_m", "dropout": "lidar_dropout", "speed_mps": "speed_mps"}


def _as_range(name: str, value: Any, option: str) -> tuple[float, float]:
    """A scalar or [low, high] -> (low, high), both ends checked against LIMITS[option]."""
    pair = list(value) if isinstance(value, (list, tuple)) else [value, value]
    if len(pair) != 2:
        raise OptionError(name, f"needs one value or [low, high], got {value!r}")
    lo, hi = (check_range(name, v, option) for v in pair)
    if lo > hi:
        raise OptionError(name, f"low {lo:g} is above high {hi:g}")
    return lo, hi


def _check_group(group: str, values: dict[str, Any]) -> dict[str, Any]:
    """The group's full settings: values over the defaults, each checked (OptionError names group.key)."""
    if not isinstance(values, dict):
        raise OptionError(group, f"must map keys to values, got {values!r}")
    defaults = DEFAULT_RANGES[group]
    unknown = sorted(set(values) - set(defaults))
    if unknown:
        raise OptionError(f"{group}.{unknown[0]}", f"unknown key; {group} takes {', '.join(defaults)}")
    out = dict(defaults)
    for key, value in values.items():
        name = f"{group}.{key}"
        if key in _OPTION:
            out[key] = _as_range(name, value, _OPTION[key])
        elif key == "families":
            out[key] = check_names(name, value, TERRAIN_FAMILIES)
        elif key == "kinds":
            out[key] = check_names(name, value, OBSTACLE_KINDS)
        elif key == "dem_files":
            out[key] = tuple(str(v) for v in ([value] if isinstance(value, str) else value))
        elif key == "rings":
            rings = tuple(sorted({int(check_range(name, v, "lidar_rings")) for v in
                                  (value if isinstance(value, (list, tuple)) else [value])}))
            if not rings:
                raise OptionError(name, "needs at least one ring count")
            out[key] = rings
        elif key == "kinds_per_world":
            pair = value if isinstance(value, (list, tuple)) else [value, value]
            lo, hi = (int(v) for v in pair)
            if not 1 <= lo <= hi <= len(OBSTACLE_KINDS):
                raise OptionError(name, f"must be [low, high] with 1 <= low <= high <= {len(OBSTACLE_KINDS)}, "
                                        f"got {value!r}")
            out[key] = (lo, hi)
    if group == "terrain":
        if "dem" in out["families"] and not out["dem_files"]:
            raise OptionError("terrain.families", "'dem' needs terrain.dem_files (elevation models to crop)")
        if out["dem_files"] and "dem" not in out["families"]:
            out["families"] = out["families"] + ("dem",)
    return out


@dataclass(frozen=True)
class RandomizationSpec:
    """Which groups are randomised, and each one's settings (DEFAULT_RANGES where not given)."""

    groups: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        unknown = [g for g in self.groups if g not in GROUPS]
        if unknown:
            raise OptionError(unknown[0], f"unknown group; choose from {', '.join(GROUPS)}")
        object.__setattr__(self, "groups", {g: _check_group(g, self.groups[g]) for g in GROUPS if g in self.groups})

    @classmethod
    def from_groups(cls, names: list[str] | tuple[str, ...] | str) -> "RandomizationSpec":
        """'terrain,lidar' or ['terrain', 'lidar'] ('all' = every group) at the default ranges."""
        if isinstance(names, str):
            names = [n.strip() for n in names.split(",") if n.strip()]
        if "all" in names:
            names = list(GROUPS)
        return cls({n: {} for n in check_names("--randomize", list(names), GROUPS)})

    @classmethod
    def from_mapping(cls, data: Any, where: str = "world config") -> "RandomizationSpec":
        """From a parsed YAML/JSON mapping: the groups, optionally under a top-level 'randomize' key."""
        if isinstance(data, dict) and set(data) == {"randomize"}:
            data = data["randomize"]
        if not isinstance(data, dict) or not data:
            raise OptionError(where, f"must map groups ({', '.join(GROUPS)}) to their settings")
        return cls({g: ({} if v is None else v) for g, v in data.items()})

    @classmethod
    def from_yaml(cls, path: str | Path) -> "RandomizationSpec":
        import yaml

        try:
            data = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise OptionError(str(path), f"cannot read ({exc})") from None
        try:
            return cls.from_mapping(data, str(path))
        except OptionError as exc:
            if exc.name == str(path):
                raise
            raise OptionError(f"{path}: {exc.name}", exc.message) from None

    def merged(self, other: "RandomizationSpec") -> "RandomizationSpec":
        """This spec plus other's groups (other's settings win for a group in both)."""
        return RandomizationSpec({**self.groups, **other.groups})

    def to_json(self) -> dict[str, dict[str, Any]]:
        return {g: {k: list(v) if isinstance(v, tuple) else v for k, v in s.items()} for g, s in self.groups.items()}


@dataclass(frozen=True)
class WorldDraw:
    """One episode's world and sensor; the defaults are today's world."""

    seed: int = 0
    randomized: tuple[str, ...] = ()
    terrain_family: str = "diamond_square"
    relief_m: float = 0.3
    dem_file: str = ""
    obstacle_kinds: tuple[str, ...] = ("blobs",)
    obstacle_density: float = 0.12
    obstacle_height_min_m: float = 0.7
    obstacle_height_max_m: float = 0.7
    lidar_rings: int = 16
    lidar_vertical_fov_deg: float = 30.0
    lidar_mount_height_m: float = DEFAULT_LIDAR_HEIGHT_M
    lidar_mount_pitch_deg: float = 0.0
    lidar_range_m: float = 12.0
    lidar_noise_sigma_m: float = 0.01
    lidar_dropout: float = 0.0
    speed_mps: float = 1.0

    def to_json(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    def to_json_text(self) -> str:
        return json.dumps(self.to_json(), sort_keys=True)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "WorldDraw":
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items() if k in known})

    def terrain_config(self, base: TerrainConfig) -> TerrainConfig:
        """base (a TerrainConfig: size, cells, field shapes) with this draw's family and obstacles."""
        return dataclasses.replace(
            base, family=self.terrain_family, terrain_max_m=self.relief_m, dem_file=self.dem_file,
            obstacle_kinds=self.obstacle_kinds, obstacle_density=self.obstacle_density,
            obstacle_height_m=self.obstacle_height_min_m,
            obstacle_height_max_m=(None if self.obstacle_height_max_m == self.obstacle_height_min_m
                                   else self.obstacle_height_max_m))

    def lidar_config(self, **kwargs: Any) -> LidarConfig:
        """A LidarConfig with this draw's sensor; kwargs (rate_hz, horizontal_steps, seed, ...) pass on."""
        return LidarConfig(channels=self.lidar_rings, vertical_fov_deg=self.lidar_vertical_fov_deg,
                           max_range_m=self.lidar_range_m, range_noise_sigma_m=self.lidar_noise_sigma_m,
                           mount_pitch_deg=self.lidar_mount_pitch_deg, dropout_prob=self.lidar_dropout, **kwargs)

    def jackal_spec(self) -> JackalSpec:
        """The Jackal with its LiDAR at this draw's mounting height."""
        return jackal_with_lidar_height(self.lidar_mount_height_m)


def _uniform(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    lo, hi = lo_hi
    return round(float(rng.uniform(lo, hi)) if hi > lo else float(lo), ROUND_DIGITS)


def _pick(rng: np.random.Generator, choices: tuple) -> Any:
    return choices[int(rng.integers(len(choices)))]


def draw_world(seed: int, spec: RandomizationSpec) -> WorldDraw:
    """The world of episode ``seed`` under ``spec`` (today's world where a group is not randomised)."""
    values: dict[str, Any] = {}
    for index, group in enumerate(GROUPS):
        if group not in spec.groups:
            continue
        s = spec.groups[group]
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), DRAW_STREAM, index]))
        if group == "terrain":
            values["terrain_family"] = _pick(rng, s["families"])
            values["relief_m"] = _uniform(rng, s["relief_m"])
            values["dem_file"] = _pick(rng, s["dem_files"]) if values["terrain_family"] == "dem" else ""
        elif group == "obstacles":
            lo, hi = s["kinds_per_world"]
            n = int(rng.integers(min(lo, len(s["kinds"])), min(hi, len(s["kinds"])) + 1))
            chosen = rng.choice(len(s["kinds"]), size=n, replace=False)
            values["obstacle_kinds"] = tuple(k for i, k in enumerate(s["kinds"]) if i in set(chosen.tolist()))
            values["obstacle_density"] = _uniform(rng, s["density"])
            a, b = sorted((_uniform(rng, s["height_m"]), _uniform(rng, s["height_m"])))
            values["obstacle_height_min_m"], values["obstacle_height_max_m"] = a, b
        elif group == "lidar":
            values["lidar_rings"] = int(_pick(rng, s["rings"]))
            for key, name in (("vertical_fov_deg", "lidar_vertical_fov_deg"), ("mount_height_m", "lidar_mount_height_m"),
                              ("mount_pitch_deg", "lidar_mount_pitch_deg"), ("range_m", "lidar_range_m"),
                              ("noise_sigma_m", "lidar_noise_sigma_m"), ("dropout", "lidar_dropout")):
                values[name] = _uniform(rng, s[key])
        else:
            values["speed_mps"] = _uniform(rng, s["speed_mps"])
    return WorldDraw(seed=int(seed), randomized=tuple(spec.groups), **values)

