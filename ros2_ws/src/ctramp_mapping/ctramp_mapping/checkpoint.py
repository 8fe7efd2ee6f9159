"""Crash-safe checkpoints of a robot's elevation map and own trajectory, plain numpy (no rclpy).

One ``.npz`` file per robot (``<dir>/<robot_id>.mapping.npz``), written atomically
(ctramp_common.atomic_file: a temp file in the same directory, fsync, ``os.replace``, fsync of
the directory). A reader therefore sees
either the previous complete checkpoint or the new one, never a half-written file, even when the
writer is killed with SIGKILL mid-write.

Contents (never pickled; loaded with ``allow_pickle=False``):
- ``format_version`` (int), ``robot_id`` (str), map geometry ``size_m``, ``cells``, ``origin_xy_m``
  (the origin at the time of the save: a rolling map's moves with the robot and is restored);
- every per-cell layer of ElevationMap.state_layers() (elevation, variance, known mask,
  observation/point counts, last update stamps, strike counters) and ``scans_fused``;
- the trajectory: ``trajectory_stamps`` (n,) and ``trajectory_xyz`` (n, 3).

``load_checkpoint`` reads and checks everything before anything is applied, and raises
CheckpointError naming what was wrong (another robot, another map size or origin (a rolling
map's origin may have moved, but by whole cells of the configured one), another format version,
a corrupt or truncated file); ``apply_checkpoint`` only takes a checked one,
so a refused checkpoint is never half-loaded.
"""
from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ctramp_common.atomic_file import CheckpointError, atomic_write, load_or_refuse
from ctramp_common.grid_shift import cell_offset
from ctramp_mapping.elevation_map import ElevationMap, ElevationMapConfig
from ctramp_mapping.trajectory_recorder import TrajectoryRecorder

FORMAT_VERSION = 1
LAYER_DTYPES: dict[str, type] = {
    "elevation": np.float32, "variance": np.float32, "known": np.bool_, "observation_count": np.uint32,
    "point_count": np.uint32, "last_update_s": np.float64, "strikes": np.uint8,
}


@dataclass(frozen=True)
class MapCheckpoint:
    """A checked checkpoint, ready to apply to a map of the same geometry."""
    robot_id: str
    layers: dict[str, np.ndarray]
    scans_fused: int
    trajectory_stamps: np.ndarray
    trajectory_xyz: np.ndarray
    origin_offset_ij: tuple[int, int] = (0, 0)   # whole cells from the configured origin (rolling)

    @property
    def known_cells(self) -> int:
        return int(np.count_nonzero(self.layers["known"]))


def checkpoint_path(directory: Path | str, robot_id: str) -> Path:
    return Path(directory) / f"{robot_id}.mapping.npz"


def save_checkpoint(path: Path | str, robot_id: str, emap: ElevationMap, trajectory: TrajectoryRecorder) -> None:
    """Write the map and trajectory to ``path`` atomically (OSError on a full or read-only disk)."""
    cfg = emap.config
    arrays = {
        "format_version": np.int64(FORMAT_VERSION), "robot_id": np.str_(robot_id),
        "size_m": np.float64(cfg.size_m), "cells": np.int64(cfg.cells),
        "origin_xy_m": np.array(emap.origin_xy_m, np.float64),
        "scans_fused": np.int64(emap.scans_fused),
        "trajectory_stamps": np.asarray(trajectory.stamps, np.float64),
        "trajectory_xyz": np.asarray(trajectory.xyz, np.float64),
        **emap.state_layers(),
    }
    def write(f) -> None:
        np.savez(f, **arrays)

    atomic_write(path, write)


def _read_all(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except FileNotFoundError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise CheckpointError(f"corrupt or truncated checkpoint {path}: {type(exc).__name__}: {exc}") from None


def _scalar(arrays: dict[str, np.ndarray], name: str, path: Path) -> object:
    if name not in arrays or arrays[name].shape != ():
        raise CheckpointError(f"corrupt checkpoint {path}: field {name!r} missing or not a scalar")
    return arrays[name].item()


def load_checkpoint(path: Path | str, config: ElevationMapConfig, robot_id: str) -> MapCheckpoint:
    """Read and check a checkpoint for this robot and map geometry; CheckpointError says why not.

    FileNotFoundError when there is none."""
    path = Path(path)
    arrays = _read_all(path)
    version = _scalar(arrays, "format_version", path)
    if version != FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {path} has format version {version}, this node reads {FORMAT_VERSION}")
    owner = _scalar(arrays, "robot_id", path)
    if owner != robot_id:
        raise CheckpointError(f"checkpoint {path} belongs to robot {owner!r}, this is {robot_id!r}")
    geometry = (_scalar(arrays, "size_m", path), _scalar(arrays, "cells", path),
                tuple(np.asarray(arrays.get("origin_xy_m", [np.nan, np.nan]), np.float64).reshape(-1).tolist()))
    want = (float(config.size_m), int(config.cells), (float(config.origin_x_m), float(config.origin_y_m)))
    offset = (0, 0)
    if config.rolling and geometry[:2] == want[:2] and len(geometry[2]) == 2:
        offset = cell_offset(want[2], geometry[2], config.resolution_m)
        if offset is None:
            raise CheckpointError(f"checkpoint {path} has origin {geometry[2]}, not whole cells from this "
                                  f"rolling map's configured origin {want[2]}")
    elif geometry != want:
        raise CheckpointError(f"checkpoint {path} is for a map of size_m, cells, origin {geometry}, "
                              f"this map is {want}")
    n = int(config.cells)
    layers: dict[str, np.ndarray] = {}
    for name, dtype in LAYER_DTYPES.items():
        arr = arrays.get(name)
        if arr is None or arr.shape != (n, n) or arr.dtype != np.dtype(dtype):
            got = "missing" if arr is None else f"{arr.dtype} {arr.shape}"
            raise CheckpointError(f"corrupt checkpoint {path}: layer {name!r} is {got}, "
                                  f"expected {np.dtype(dtype)} ({n}, {n})")
        layers[name] = arr
    if not np.array_equal(layers["known"], ~np.isnan(layers["elevation"])):
        raise CheckpointError(f"corrupt checkpoint {path}: known mask does not match the elevation layer")
    stamps = np.asarray(arrays.get("trajectory_stamps", np.empty(0)), np.float64)
    xyz = np.asarray(arrays.get("trajectory_xyz", np.empty((0, 3))), np.float64)
    if stamps.ndim != 1 or xyz.shape != (stamps.shape[0], 3):
        raise CheckpointError(f"corrupt checkpoint {path}: trajectory stamps {stamps.shape} and points "
                              f"{xyz.shape} do not match")
    if not (np.isfinite(stamps).all() and np.isfinite(xyz).all() and np.all(np.diff(stamps) > 0)):
        raise CheckpointError(f"corrupt checkpoint {path}: trajectory has non-finite or non-increasing values")
    scans = _scalar(arrays, "scans_fused", path)
    return MapCheckpoint(robot_id=owner, layers=layers, scans_fused=int(scans),
                         trajectory_stamps=stamps, trajectory_xyz=xyz, origin_offset_ij=offset)


def apply_checkpoint(ckpt: MapCheckpoint, emap: ElevationMap, trajectory: TrajectoryRecorder) -> None:
    """Replace the map's state and the trajectory with a checked checkpoint's."""
    emap.restore_layers(ckpt.layers, ckpt.scans_fused, ckpt.origin_offset_ij)
    trajectory.restore(ckpt.trajectory_stamps, ckpt.trajectory_xyz)


class Checkpointer:
    """The mapping node's checkpoint file: restore once at start, save when something changed."""

    def __init__(self, directory: Path | str, robot_id: str) -> None:
        self.path = checkpoint_path(directory, robot_id)
        self.robot_id = robot_id
        self.saves = 0
        self._saved: tuple[int, int] | None = None

    def restore(self, emap: ElevationMap, trajectory: TrajectoryRecorder) -> MapCheckpoint | None:
        """Apply the checkpoint if there is one (None if not); CheckpointError if it is refused.

        A refused file is renamed to ``<name>.refused`` (kept for inspection, never overwritten
        by this node's own checkpoints)."""
        ckpt = load_or_refuse(self.path, lambda path: load_checkpoint(path, emap.config, self.robot_id))
        if ckpt is None:
            return None
        apply_checkpoint(ckpt, emap, trajectory)
        self._saved = (emap.revision, trajectory.revision)
        return ckpt

    def save_if_changed(self, emap: ElevationMap, trajectory: TrajectoryRecorder) -> bool:
        state = (emap.revision, trajectory.revision)
        if state == self._saved:
            return False
        save_checkpoint(self.path, self.robot_id, emap, trajectory)
        self._saved = state
        self.saves += 1
        return True
