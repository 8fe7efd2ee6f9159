"""Layers, odometry buffer and trajectory recorder (no rclpy)."""
from __future__ import annotations

import numpy as np
import pytest

from ctramp_mapping.elevation_map import ElevationMap, ElevationMapConfig
from ctramp_mapping.layers import (ObstacleConfig, height_occupancy, local_ground, obstacle_grid, obstacle_mask,
                                   window_cells)
from ctramp_mapping.odometry_buffer import OdometryBuffer, OdometryBufferConfig
from ctramp_mapping.trajectory_recorder import TrajectoryRecorder
from ctramp_common.transforms import quat_to_rotation, slerp, yaw_to_quat


def test_height_occupancy_encoding() -> None:
    elev = np.array([[np.nan, -0.2, 0.0, 0.004], [0.006, 0.5, 1.0, 3.0]], np.float32)
    np.testing.assert_array_equal(height_occupancy(elev), [[-1, 0, 0, 0], [1, 50, 100, 100]])
    assert height_occupancy(elev).dtype == np.int8


def test_obstacle_layer_on_slope_with_box_and_unknown() -> None:
    res = 0.1
    n = 60
    x = (np.arange(n) + 0.5) * res
    elev = np.tile((0.1 * x).astype(np.float32), (n, 1))          # 10% slope along x: not an obstacle
    elev[20:30, 20:30] += 0.7                                     # a box 0.7 m above the slope
    elev[40:45, 40:45] += 0.4                                     # a low step: not an obstacle
    elev[:, 55:] = np.nan
    grid = obstacle_grid(elev, res, ObstacleConfig(0.6, 1.2, 0.45, 0.6))
    truth = np.zeros((n, n), bool)
    truth[20:30, 20:30] = True
    assert (grid[:, 55:] == -1).all()
    np.testing.assert_array_equal(grid[:, :55] == 100, truth[:, :55])
    assert set(np.unique(grid)) == {-1, 0, 100}
    ground = local_ground(elev, res, 1.2)
    assert not np.isnan(ground).any()                              # every cell has known cells within 0.6 m
    assert np.isnan(local_ground(np.full((5, 5), np.nan, np.float32), res)).all()
    assert window_cells(1.2, res) == 13 and window_cells(0.05, res) == 3


def test_step_test_flags_walls_seen_below_their_top() -> None:
    elev = np.zeros((20, 20), np.float32)
    elev[:, 10:] = np.nan          # unseen far side
    elev[:, 9] = 0.55              # wall rim read from below: under the 0.6 m height test
    elev[:, 5] = 0.3               # a 0.3 m step: neither test
    assert obstacle_mask(elev, 0.1, ObstacleConfig(step_height_m=0.45))[:, 9].all()
    assert obstacle_mask(elev, 0.1).sum() == 20
    assert not obstacle_mask(elev, 0.1, ObstacleConfig(step_height_m=0.0)).any()
    with pytest.raises(ValueError, match="ground_window_m"):
        ObstacleConfig(ground_window_m=0.0).validate()


def test_obstacle_mask_ignores_unknown_neighbours_and_lone_cells() -> None:
    elev = np.full((10, 10), np.nan, np.float32)
    elev[5, 5] = 2.0                       # alone: its own ground, so not an obstacle
    assert not obstacle_mask(elev, 0.1).any()
    elev[5, 4] = 0.0
    assert obstacle_mask(elev, 0.1)[5, 5] and obstacle_mask(elev, 0.1).sum() == 1


def test_elevation_map_obstacle_layer_method() -> None:
    emap = ElevationMap(ElevationMapConfig(size_m=5.0, cells=50))
    t = np.array([2.5, 2.5, 0.3])
    pts = np.array([[3.05, 2.55, 0.0], [3.15, 2.55, 0.0], [3.25, 2.55, 0.9]]) - t
    emap.fuse(pts, np.eye(3), t, 0.0)
    layer = emap.obstacle_layer()
    assert layer[25, 32] == 100 and layer[25, 30] == 0 and layer[0, 0] == -1


def test_odometry_buffer_interpolates_and_refuses_gaps_and_old_stamps() -> None:
    buf = OdometryBuffer(OdometryBufferConfig(capacity=5, max_gap_s=0.5, tolerance_s=0.05))
    assert not buf.lookup(0.0).ok
    for k in range(4):
        assert buf.add(0.1 * k, [k, 0, 0], yaw_to_quat(0.2 * k)) == ""
    got = buf.lookup(0.15)
    np.testing.assert_allclose(got.position, [1.5, 0, 0], atol=1e-9)
    np.testing.assert_allclose(quat_to_rotation(got.quaternion), quat_to_rotation(yaw_to_quat(0.3)), atol=1e-9)
    assert "out-of-order" in buf.add(0.2, [0, 0, 0], [0, 0, 0, 1])
    assert buf.add(0.4, [np.nan, 0, 0], [0, 0, 0, 1])
    assert buf.rejected == 2
    assert buf.lookup(0.33).ok and not buf.lookup(0.4).ok          # 0.1 s after the newest
    assert "before the oldest" in buf.lookup(-0.2).reason
    assert buf.add(1.5, [9, 0, 0], [0, 0, 0, 1]) == ""            # 1.2 s gap after 0.3
    assert "gap" in buf.lookup(1.0).reason
    for k in range(3):                                            # wrap the ring
        buf.add(1.6 + 0.1 * k, [10 + k, 0, 0], [0, 0, 0, 1])
    assert len(buf) == 5
    np.testing.assert_allclose(buf.lookup(1.75).position, [11.5, 0, 0], atol=1e-9)
    assert "before the oldest" in buf.lookup(0.1).reason


def test_slerp_midpoint_and_shortest_path() -> None:
    q = slerp(yaw_to_quat(0.0), yaw_to_quat(1.0), 0.5)
    np.testing.assert_allclose(q, yaw_to_quat(0.5), atol=1e-9)
    q = slerp(yaw_to_quat(0.1), -yaw_to_quat(0.3), 0.5)            # same rotation, flipped sign
    np.testing.assert_allclose(quat_to_rotation(q), quat_to_rotation(yaw_to_quat(0.2)), atol=1e-9)


def test_trajectory_recorder_downsamples_by_distance() -> None:
    rec = TrajectoryRecorder(min_distance_m=0.125, initial_capacity=2)   # binary-exact steps
    xs = np.arange(0, 1.0001, 0.0625)
    for k, x in enumerate(xs):
        rec.add(0.1 * k, float(x), 0.5, 0.1)
    np.testing.assert_allclose(rec.xyz[:, 0], np.arange(0, 1.0001, 0.125), atol=1e-9)
    assert len(rec) == 9 and rec.stamps[0] == 0.0 and np.all(np.diff(rec.stamps) > 0)
    assert not rec.add(0.0, 5.0, 5.0)                               # older stamp
    assert not rec.add(100.0, float("nan"), 0.0)
    assert rec.rejected == 2 and len(rec) == 9
    with pytest.raises(ValueError, match="min_distance_m"):
        TrajectoryRecorder(min_distance_m=-1.0)


def test_implausible_odometry_is_refused_before_it_can_poison_the_buffer() -> None:
    from ctramp_mapping.odometry_buffer import implausible_pose

    ok = np.array([5.0, 5.0, 0.1])
    assert implausible_pose(10.0, 9.0, 5.0, ok, (0.0, 0.0), 30.0) == ""
    assert "ahead of the clock" in implausible_pose(3.0e9, 9.0, 5.0, ok, (0.0, 0.0), 30.0)
    assert implausible_pose(3.0e9, 0.0, 5.0, ok, (0.0, 0.0), 30.0) == ""        # no clock yet
    assert implausible_pose(3.0e9, 9.0, 0.0, ok, (0.0, 0.0), 30.0) == ""        # check off
    assert "outside the map" in implausible_pose(10.0, 9.0, 5.0, np.array([1e30, 5.0, 0.0]), (0.0, 0.0), 30.0)
    assert implausible_pose(10.0, 9.0, 5.0, np.array([-29.0, 59.0, 0.0]), (0.0, 0.0), 30.0) == ""


def test_poses_stamped_in_the_future_can_be_forgotten() -> None:
    """A pose taken before /clock ran may be 1e6 s ahead; dropping it lets true poses in again."""
    buf = OdometryBuffer(OdometryBufferConfig(capacity=4, max_gap_s=2.0))
    rec = TrajectoryRecorder(min_distance_m=0.0)
    q = np.array([0.0, 0.0, 0.0, 1.0])
    for t in (1.0, 2.0, 3.0, 4.0, 1e6):   # the ring wraps: the oldest pose is overwritten
        assert buf.add(t, np.array([t, 0.0, 0.0]), q) == ""
        assert rec.add(t, t, 0.0)
    assert "out-of-order" in buf.add(5.0, np.zeros(3), q) and not rec.add(5.0, 5.0, 0.0)
    revision = rec.revision
    assert buf.drop_after(10.0) == 1 and rec.drop_after(10.0) == 1 and rec.revision > revision
    assert buf.newest_stamp_s == 4.0 and len(buf) == 3 and list(rec.stamps) == [1.0, 2.0, 3.0, 4.0]
    assert buf.add(5.0, np.array([5.0, 0.0, 0.0]), q) == "" and rec.add(5.0, 5.0, 0.0)
    assert np.allclose(buf.lookup(4.5).position, [4.5, 0.0, 0.0])
    assert buf.drop_after(10.0) == 0 and rec.drop_after(10.0) == 0
