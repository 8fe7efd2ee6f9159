"""The rolling (robot-centric) elevation map: when it moves, what every layer keeps, checkpoints.

The 150 m drive through the mapping and inference nodes is tests/test_rolling_map_drive.py.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ctramp_mapping import checkpoint as ck
from ctramp_mapping.elevation_map import ElevationMap, ElevationMapConfig
from ctramp_mapping.mapping_config import configs_from_parameters
from ctramp_mapping.trajectory_recorder import TrajectoryRecorder

CFG = ElevationMapConfig(size_m=10.0, cells=50, origin_x_m=-5.0, origin_y_m=-5.0, rolling=True,
                         rolling_threshold_m=1.0, min_range_m=0.0)
RES = CFG.resolution_m


def ground_patch(cx: float, cy: float, half_m: float = 2.0, z: float = 0.1) -> np.ndarray:
    """World points on a square around (cx, cy), one per cell (RES = 0.2 m)."""
    g = np.arange(-half_m, half_m, RES) + RES / 2
    xs, ys = np.meshgrid(cx + g, cy + g)
    return np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, z)])


def fuse_at(emap: ElevationMap, sensor_xy: tuple[float, float], world: np.ndarray, stamp: float):
    t = np.array([sensor_xy[0], sensor_xy[1], 0.5])
    return emap.fuse(world - t, np.eye(3), t, stamp)


def test_fixed_map_is_the_default_and_never_moves() -> None:
    emap = ElevationMap(replace(CFG, rolling=False))
    stats = fuse_at(emap, (4.0, 0.0), ground_patch(4.0, 0.0), 1.0)
    assert emap.origin_xy_m == (-5.0, -5.0) and stats.shift_ij == (0, 0) and emap.shifts == 0
    assert stats.n_outside_map > 0            # the patch runs over the fixed map's edge
    assert ElevationMapConfig().rolling is False
    node_cfg, map_cfg = configs_from_parameters({})
    assert map_cfg.rolling is False


def test_moves_by_whole_cells_only_beyond_the_threshold() -> None:
    emap = ElevationMap(CFG)
    assert fuse_at(emap, (0.9, -0.9), ground_patch(0.9, -0.9), 1.0).shift_ij == (0, 0)
    assert emap.origin_xy_m == (-5.0, -5.0)
    stats = fuse_at(emap, (1.26, 0.35), ground_patch(1.26, 0.35), 2.0)
    di, dj = stats.shift_ij
    assert (di, dj) == (6, 2)
    ox, oy = emap.origin_xy_m
    assert ox == pytest.approx(-5.0 + di * RES) and oy == pytest.approx(-5.0 + dj * RES)
    # the sensor is at the centre again, to half a cell
    assert abs(1.26 - (ox + 5.0)) <= RES / 2 and abs(0.35 - (oy + 5.0)) <= RES / 2
    assert stats.n_outside_map == 0 and emap.shifts == 1


def test_every_layer_keeps_the_overlap_and_drops_what_falls_off() -> None:
    emap = ElevationMap(CFG)
    for k, x in enumerate((-1.0, 0.0, 1.0)):   # three scans: counts > 1, strikes 0, stamps set
        fuse_at(emap, (0.0, 0.0), ground_patch(x, 0.0, z=0.1 + 0.01 * k), 1.0 + k)
    before = {name: arr.copy() for name, arr in emap.state_layers().items()}
    probe = np.array([[-2.1, 0.1], [0.1, 0.1], [2.9, -1.9], [-2.9, 0.1], [-4.9, -4.9]])   # cell centres
    pi, pj = emap.cell_of(probe[:, 0], probe[:, 1])
    old = {name: arr[pj, pi] for name, arr in before.items()}
    revision = emap.revision
    emap.shift(12, -2)                         # 2.4 m east, 0.4 m south
    assert emap.revision == revision + 1 and emap.origin_xy_m == pytest.approx((-2.6, -5.4))
    ni, nj = emap.cell_of(probe[:, 0], probe[:, 1])
    inside = (ni >= 0) & (ni < 50) & (nj >= 0) & (nj < 50)
    assert inside.tolist() == [True, True, True, False, False]     # the last two fell off
    assert all(old["known"][:4])
    for name, arr in emap.state_layers().items():
        np.testing.assert_array_equal(arr[nj[inside], ni[inside]], old[name][inside], err_msg=name)
    # what came in (the east strip, the south rows) was never observed
    assert np.isnan(emap.elevation[:, 38:]).all() and np.isnan(emap.variance[:, 38:]).all()
    assert not emap.known[:2].any() and (emap.observation_count[:, 38:] == 0).all()
    assert (emap.point_count[:2] == 0).all() and np.isnan(emap.last_update_s[:, 38:]).all()
    assert int(emap.known.sum()) < int(before["known"].sum())
    emap.shift(60, 0)                          # farther than the square: nothing is left
    assert not emap.known.any() and not emap.point_count.any()


def test_rolling_threshold_is_checked() -> None:
    with pytest.raises(ValueError, match="rolling_threshold_m"):
        ElevationMap(replace(CFG, rolling_threshold_m=5.0))          # half of size_m
    with pytest.raises(ValueError, match="parameter rolling_threshold_m"):
        configs_from_parameters({"rolling": True, "rolling_threshold_m": -1.0})


def test_checkpoint_stores_and_restores_the_moved_origin(tmp_path: Path) -> None:
    emap, traj = ElevationMap(CFG), TrajectoryRecorder(0.1)
    for k in range(6):
        x = 1.5 * k
        fuse_at(emap, (x, 0.0), ground_patch(x, 0.0), 1.0 + k)
        traj.add(1.0 + k, x, 0.0, 0.0)
    assert emap.shifts >= 2 and emap.origin_xy_m[0] > 0
    path = tmp_path / "robot1.mapping.npz"
    ck.save_checkpoint(path, "robot1", emap, traj)
    fresh = ElevationMap(CFG)
    ck.apply_checkpoint(ck.load_checkpoint(path, CFG, "robot1"), fresh, TrajectoryRecorder(0.1))
    assert fresh.origin_xy_m == emap.origin_xy_m
    for name, arr in emap.state_layers().items():
        np.testing.assert_array_equal(fresh.state_layers()[name], arr, err_msg=name)
    # it goes on rolling from there: the same next scan moves both maps alike
    a, b = fuse_at(emap, (12.0, 0.0), ground_patch(12.0, 0.0), 9.0), fuse_at(fresh, (12.0, 0.0), ground_patch(12.0, 0.0), 9.0)
    assert a.shift_ij == b.shift_ij and fresh.origin_xy_m == emap.origin_xy_m


def test_checkpoint_of_a_moved_map_is_refused_by_a_fixed_map_or_another_lattice(tmp_path: Path) -> None:
    emap = ElevationMap(CFG)
    fuse_at(emap, (3.0, 0.0), ground_patch(3.0, 0.0), 1.0)
    path = tmp_path / "robot1.mapping.npz"
    ck.save_checkpoint(path, "robot1", emap, TrajectoryRecorder(0.1))
    with pytest.raises(ck.CheckpointError, match="origin"):
        ck.load_checkpoint(path, replace(CFG, rolling=False), "robot1")
    with pytest.raises(ck.CheckpointError, match="not whole cells"):
        ck.load_checkpoint(path, replace(CFG, origin_x_m=-5.05), "robot1")
    # a fixed map's checkpoint is taken by a rolling map at its configured origin
    fixed = ElevationMap(replace(CFG, rolling=False))
    fuse_at(fixed, (0.0, 0.0), ground_patch(0.0, 0.0), 1.0)
    ck.save_checkpoint(path, "robot1", fixed, TrajectoryRecorder(0.1))
    assert ck.load_checkpoint(path, CFG, "robot1").origin_offset_ij == (0, 0)
