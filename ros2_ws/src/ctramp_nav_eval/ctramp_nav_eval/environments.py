"""Where each environment's world comes from: generated from the seed, a terrain file, or a world draw.

- generated (no option): today's worlds, ctramp_datasets.episode.make_terrain(seed) at the
  setting's obstacle density;
- terrain files (``ctramp-nav-eval --terrain-dir DIR``): environment k (seed seed0 + k) runs on
  the k-th .npy/.png of DIR in sorted order, read as the sim reads its ``terrain_file``
  (ctramp_sim.terrain.load_terrain: the file's heights, obstacles by the project's height rule,
  Terrain.from_heights); starts and goals are still drawn from the seed;
- world draws (``--world-config FILE.yaml``, the dataset generator's randomisation spec):
  draw_world(seed, spec) sets the terrain family, relief and obstacles and, when those groups are
  given, the LiDAR and the navigator's cruise speed, as ctramp_datasets.episode.run_episode does.

EnvironmentSource lives in the driver and checks every input before a run starts; per unit it
fills the plain, picklable SimSettings.terrain_file / world_draw, from which ``environment`` (and
nav_sim.make_environment) rebuilds the world in whichever worker process runs the unit.

A draw's LiDAR mounting height is the Jackal's in the nav sim's worlds (SimSettings.jackal_spec).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np

from ctramp_datasets.episode import EpisodeConfig, make_terrain
from ctramp_navigation.traversability import largest_traversable_region
from ctramp_sim.terrain import Terrain, TerrainConfig, TerrainFileError, load_terrain
from ctramp_sim.world_draw import RandomizationSpec, WorldDraw, draw_world

TERRAIN_SUFFIXES = (".npy", ".png")
MIN_REGION_CELLS = 100      # goal reaching draws its two starts only from a larger region
MODEL_WORLD_SIZE_M = TerrainConfig().size_m   # the extent of the worlds the shipped models saw
Settings = TypeVar("Settings")   # nav_sim.SimSettings (which imports this module)


def environment(seed: int, base: TerrainConfig, terrain_file: str = "", draw: WorldDraw | None = None
                ) -> tuple[Terrain, np.ndarray, WorldDraw | None]:
    """(terrain, its largest traversable region, the world draw or None) of one unit: the terrain
    file if given, else the seed's world of base (a TerrainConfig) with the draw's terrain and obstacles."""
    if terrain_file:
        terrain = load_terrain(terrain_file)
        return terrain, largest_traversable_region(terrain), None
    cfg = base if draw is None else draw.terrain_config(base)
    terrain, region = make_terrain(dataclasses.replace(EpisodeConfig(), terrain=cfg), seed)
    return terrain, region, draw


def terrain_files(directory: str | Path) -> list[Path]:
    """The terrain files of a directory (.npy / .png, each with its .json sidecar), sorted by name."""
    d = Path(directory)
    if not d.is_dir():
        raise TerrainFileError(d, "no such directory")
    files = sorted(p for p in d.iterdir() if p.is_file() and p.suffix.lower() in TERRAIN_SUFFIXES)
    if not files:
        raise TerrainFileError(d, "holds no terrain file (.npy or 16-bit .png, each with a .json sidecar)")
    return files


def check_terrain_file(path: str | Path) -> Terrain:
    """The file's terrain, or OSError / TerrainFileError naming the file and what is wrong."""
    terrain = load_terrain(path)
    ny, nx = terrain.shape
    if ny != nx:
        raise TerrainFileError(path, f"wrong shape ({ny}, {nx}): the experiments need a square grid "
                                     "(the robots' elevation maps are square)")
    cells = int(largest_traversable_region(terrain).sum())
    if cells <= MIN_REGION_CELLS:
        raise TerrainFileError(path, f"its largest traversable region has {cells} cells; the experiments "
                                     f"draw starts and goals from it and need more than {MIN_REGION_CELLS}")
    return terrain


@dataclass(frozen=True)
class EnvironmentSource:
    """The worlds of one experiment run: generated (the default), terrain files or world draws."""

    seed0: int
    terrain_files: tuple[str, ...] = ()
    obstacle_fractions: tuple[float, ...] = ()    # per terrain file, recorded as the rows' density
    world_spec: RandomizationSpec | None = None
    notes: tuple[str, ...] = ()                   # what the user should know about these worlds

    @classmethod
    def from_terrain_dir(cls, directory: str | Path, seed0: int, envs: int) -> "EnvironmentSource":
        """Every file of the directory checked; ValueError / OSError naming the first bad one."""
        files = terrain_files(directory)
        if envs > len(files):
            raise ValueError(f"--envs {envs} needs {envs} terrain files, but {directory} has {len(files)} "
                             f"(environment k runs on the k-th file; files are not reused): use --envs "
                             f"{len(files)} or add files")
        terrains = [check_terrain_file(f) for f in files]
        other = [f"{f.name} ({t.size_xy_m[0]:g} m)" for f, t in zip(files, terrains)
                 if abs(t.size_xy_m[0] - MODEL_WORLD_SIZE_M) > 1e-6]
        notes = (f"{', '.join(other[:3])}{' and others' if len(other) > 3 else ''} span another extent than the "
                 f"shipped models' {MODEL_WORLD_SIZE_M:g} m worlds: the models scale the map to their frame but "
                 "not the peer's trajectory, so the trajectory variants see the two misaligned",) if other else ()
        return cls(seed0, tuple(str(f.resolve()) for f in files),   # absolute: Ray workers may run elsewhere
                   tuple(round(float(t.obstacle_mask.mean()), 4) for t in terrains), notes=notes)

    @classmethod
    def from_world_config(cls, path: str | Path, seed0: int) -> "EnvironmentSource":
        """The spec of a --world-config file; ValueError (world_options.OptionError) names a bad key or
        value; elevation models it names are read and checked here, as ctramp-generate-dataset does."""
        from argparse import Namespace

        from ctramp_datasets.cli import randomization_from_args
        spec = randomization_from_args(Namespace(randomize=None, world_config=Path(path), dem_file=[],
                                                 size_m=TerrainConfig().size_m))
        notes = ()
        return cls(seed0, world_spec=spec, notes=notes)

    def settings_for(self, seed: int, settings: Settings, setting_density: bool) -> Settings:
        """settings with this seed's world. setting_density: the setting's obstacle density wins over a
        drawn one (the dense setting); otherwise a drawn density is used and recorded."""
        if self.terrain_files:
            k = seed - self.seed0
            return dataclasses.replace(settings, terrain_file=self.terrain_files[k],
                                       obstacle_density=self.obstacle_fractions[k])
        if self.world_spec is None:
            return settings
        draw = draw_world(seed, self.world_spec)
        if setting_density or "obstacles" not in draw.randomized:
            draw = dataclasses.replace(draw, obstacle_density=settings.obstacle_density)
        return dataclasses.replace(settings, world_draw=draw, obstacle_density=draw.obstacle_density)


def terrain_line(rows: list[dict]) -> str:
    """The report's line saying which terrain its rows ran on (each row's terrain_file / world_draw)."""
    files = sorted({r["terrain_file"] for r in rows if r.get("terrain_file")})
    draws = [r["world_draw"] for r in rows if r.get("world_draw")]
    parts = []
    if any(not r.get("terrain_file") and not r.get("world_draw") for r in rows):
        parts.append("generated from each seed (the training worlds' generator)")
    if files:
        shown = ", ".join(files[:6]) + (f" and {len(files) - 6} more" if len(files) > 6 else "")
        parts.append(f"{len(files)} terrain file{'s' if len(files) > 1 else ''} ({shown}; `terrain_file` of each row)")
    if draws:
        groups = sorted({g for d in draws for g in d["randomized"]})
        families = sorted({d["terrain_family"] for d in draws})
        parts.append(f"drawn per seed by --world-config (randomised: {', '.join(groups)}; terrain families: "
                     f"{', '.join(families)}; `world_draw` of each row)")
    return "Terrain: " + ("; ".join(parts) if parts else "no rows") + "."
