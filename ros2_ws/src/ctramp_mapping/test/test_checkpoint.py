"""Map checkpoints: round trip, atomic replacement, and every refusal (never half-loaded)."""
from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from ctramp_mapping import checkpoint as ck
from ctramp_mapping.elevation_map import ElevationMap, ElevationMapConfig
from ctramp_mapping.trajectory_recorder import TrajectoryRecorder

CFG = ElevationMapConfig(size_m=10.0, cells=50)


def mapped(seed: int = 0) -> tuple[ElevationMap, TrajectoryRecorder]:
    """A map with a few scans fused and a short trajectory."""
    rng = np.random.default_rng(seed)
    emap, traj = ElevationMap(CFG), TrajectoryRecorder(0.1)
    for k in range(3):
        pts = np.column_stack([rng.uniform(-3, 3, 500), rng.uniform(-3, 3, 500), rng.uniform(-0.5, 0.2, 500)])
        emap.fuse(pts, np.eye(3), np.array([5.0, 5.0, 0.4]), 1.0 + k)
    for k in range(20):
        traj.add(1.0 + 0.1 * k, 2.0 + 0.2 * k, 5.0, 0.1)
    return emap, traj


def assert_same_state(a: ElevationMap, b: ElevationMap) -> None:
    for name, arr in a.state_layers().items():
        np.testing.assert_array_equal(b.state_layers()[name], arr, err_msg=name)


def test_round_trip_restores_every_layer_and_the_trajectory(tmp_path: Path) -> None:
    emap, traj = mapped()
    path = ck.checkpoint_path(tmp_path / "ckpt", "robot1")
    ck.save_checkpoint(path, "robot1", emap, traj)
    assert path.name == "robot1.mapping.npz" and path.is_file()
    fresh, fresh_traj = ElevationMap(CFG), TrajectoryRecorder(0.1)
    ckpt = ck.load_checkpoint(path, CFG, "robot1")
    assert ckpt.known_cells == int(emap.known.sum()) > 100
    ck.apply_checkpoint(ckpt, fresh, fresh_traj)
    assert_same_state(emap, fresh)
    assert fresh.scans_fused == 3 and fresh.revision > 0
    np.testing.assert_array_equal(fresh_traj.stamps, traj.stamps)
    np.testing.assert_array_equal(fresh_traj.xyz, traj.xyz)
    # The restored map keeps fusing and the trajectory keeps growing.
    assert fresh_traj.add(10.0, 9.0, 5.0) and len(fresh_traj) == 21
    assert not fresh.fuse(np.array([[1.0, 0.0, -0.3]]), np.eye(3), np.array([5.0, 5.0, 0.4]), 0.5).rejected


def test_restored_trajectory_follows_a_restarted_clock() -> None:
    _, traj = mapped()
    assert traj.continue_at(100.0) == 0.0          # clock ahead: nothing to do
    shift = traj.continue_at(0.5)                  # resumed run: sim clock began again
    assert shift < 0 and traj.stamps[-1] < 0.5 and np.all(np.diff(traj.stamps) > 0)
    assert traj.add(0.5, 9.0, 5.0)


def test_checkpointer_saves_only_changes_and_restores(tmp_path: Path) -> None:
    emap, traj = mapped()
    saver = ck.Checkpointer(tmp_path, "robot2")
    assert saver.save_if_changed(emap, traj) and not saver.save_if_changed(emap, traj)
    traj.add(50.0, 9.0, 9.0)
    assert saver.save_if_changed(emap, traj) and saver.saves == 2
    fresh, fresh_traj = ElevationMap(CFG), TrajectoryRecorder()
    assert ck.Checkpointer(tmp_path / "none", "robot2").restore(fresh, fresh_traj) is None
    assert ck.Checkpointer(tmp_path, "robot2").restore(fresh, fresh_traj) is not None
    assert_same_state(emap, fresh)
    assert len(fresh_traj) == 21


def test_write_is_atomic_old_checkpoint_survives_a_failed_write(tmp_path: Path, monkeypatch) -> None:
    emap, traj = mapped()
    path = tmp_path / "robot1.mapping.npz"
    ck.save_checkpoint(path, "robot1", emap, traj)
    before = path.read_bytes()
    bigger, _ = mapped(seed=1)

    def crash(*args, **kwargs):
        raise OSError("disk full (simulated)")

    import ctramp_common.atomic_file as atomic_file

    monkeypatch.setattr(atomic_file.os, "replace", crash)
    with pytest.raises(OSError, match="disk full"):
        ck.save_checkpoint(path, "robot1", bigger, traj)
    assert path.read_bytes() == before                                   # old one intact
    assert [p.name for p in tmp_path.iterdir()] == [path.name]           # no temp file left
    ck.load_checkpoint(path, CFG, "robot1")


def test_a_killed_writer_leaves_only_a_temp_file_that_is_never_read(tmp_path: Path) -> None:
    emap, traj = mapped()
    path = tmp_path / "robot1.mapping.npz"
    ck.save_checkpoint(path, "robot1", emap, traj)
    (tmp_path / f".{path.name}.x.tmp").write_bytes(path.read_bytes()[:100])   # a writer died mid-write
    ck.load_checkpoint(path, CFG, "robot1")


def saved(tmp_path: Path, **override) -> Path:
    """A checkpoint with some fields replaced by hand (as another version or a bad writer would)."""
    emap, traj = mapped()
    path = tmp_path / "robot1.mapping.npz"
    ck.save_checkpoint(path, "robot1", emap, traj)
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(override)
    for k in [k for k, v in override.items() if v is None]:
        arrays.pop(k)
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    return path


@pytest.mark.parametrize("override, config, robot, message", [
    ({}, ElevationMapConfig(size_m=10.0, cells=64), "robot1", "map of size_m, cells, origin"),
    ({}, ElevationMapConfig(size_m=12.0, cells=50), "robot1", "map of size_m, cells, origin"),
    ({}, ElevationMapConfig(size_m=10.0, cells=50, origin_x_m=-5.0), "robot1", "map of size_m, cells, origin"),
    ({}, CFG, "robot2", "belongs to robot 'robot1', this is 'robot2'"),
    ({"format_version": np.int64(99)}, CFG, "robot1", "format version 99"),
    ({"format_version": None}, CFG, "robot1", "'format_version' missing"),
    ({"variance": np.zeros((50, 49), np.float32)}, CFG, "robot1", "layer 'variance'"),
    ({"point_count": np.zeros((50, 50), np.int64)}, CFG, "robot1", "layer 'point_count'"),
    ({"known": np.ones((50, 50), bool)}, CFG, "robot1", "known mask does not match"),
    ({"trajectory_xyz": np.zeros((3, 3))}, CFG, "robot1", "trajectory stamps"),
    ({"trajectory_stamps": np.full(20, np.nan)}, CFG, "robot1", "non-finite or non-increasing"),
])
def test_mismatching_checkpoints_are_refused_by_name(tmp_path: Path, override, config, robot, message) -> None:
    path = saved(tmp_path, **override)
    with pytest.raises(ck.CheckpointError, match=message.replace("(", r"\(").replace(")", r"\)")) as err:
        ck.load_checkpoint(path, config, robot)
    assert str(path) in str(err.value)


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty", "pickle", "flipped"])
def test_corrupt_files_are_refused_and_never_half_loaded(tmp_path: Path, damage: str) -> None:
    emap, traj = mapped()
    path = tmp_path / "robot1.mapping.npz"
    ck.save_checkpoint(path, "robot1", emap, traj)
    data = path.read_bytes()
    if damage == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        path.write_bytes(os.urandom(4096))
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "pickle":   # an object array needs pickle: refused, never unpickled
        with zipfile.ZipFile(path, "a") as z:
            with z.open("evil.npy", "w") as f:
                np.save(f, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    else:                      # a flipped byte inside the stored elevation layer: CRC error
        at = data.index(b"elevation.npy") + 400
        path.write_bytes(data[:at] + bytes([data[at] ^ 0xFF]) + data[at + 1:])
    target, target_traj = ElevationMap(CFG), TrajectoryRecorder()
    with pytest.raises(ck.CheckpointError, match="corrupt"):
        ck.Checkpointer(tmp_path, "robot1").restore(target, target_traj)
    assert not target.known.any() and len(target_traj) == 0 and target.revision == 0
    assert not path.exists() and (tmp_path / "robot1.mapping.npz.refused").read_bytes() != b"x"
