"""Core fusion tests on synthetic clouds (no rclpy)."""
from __future__ import annotations

import numpy as np
import pytest

from ctramp_mapping.elevation_map import ElevationMap, ElevationMapConfig
from ctramp_common.transforms import quat_to_rotation, yaw_to_quat

EYE = np.eye(3)


def small_map(**kw) -> ElevationMap:
    return ElevationMap(ElevationMapConfig(size_m=10.0, cells=100, **kw))  # 0.1 m cells


def cell_centres_cloud(ij: list[tuple[int, int]], z_m: float, sensor_xyz: np.ndarray, res: float = 0.1) -> np.ndarray:
    """Sensor-frame points (identity rotation) at the centres of the given cells, at height z_m."""
    world = np.array([[(i + 0.5) * res, (j + 0.5) * res, z_m] for i, j in ij])
    return world - sensor_xyz


def snapshot(emap: ElevationMap) -> tuple[np.ndarray, ...]:
    return (emap.elevation.copy(), emap.variance.copy(), emap.observation_count.copy(),
            emap.point_count.copy(), emap.last_update_s.copy())


def assert_unchanged(emap: ElevationMap, snap: tuple[np.ndarray, ...]) -> None:
    for a, b in zip(snapshot(emap), snap):
        np.testing.assert_array_equal(a, b)


def test_plane_is_mapped_at_its_height_in_the_right_cells() -> None:
    emap = small_map(min_range_m=0.0)
    t = np.array([5.0, 5.0, 0.5])
    rng = np.random.default_rng(0)
    xy = rng.uniform(2.0, 8.0, (4000, 2))
    world = np.column_stack([xy, np.full(len(xy), 0.2)])
    stats = emap.fuse(world - t, EYE, t, 1.0)
    assert stats.rejected == "" and stats.n_used == 4000
    i, j = np.floor(xy[:, 0] / 0.1).astype(int), np.floor(xy[:, 1] / 0.1).astype(int)
    assert emap.known[j, i].all()
    assert emap.known.sum() == len(set(zip(i, j))) == stats.n_cells
    np.testing.assert_allclose(emap.elevation[emap.known], 0.2, atol=1e-5)
    assert emap.point_count.sum() == 4000
    assert (emap.observation_count[emap.known] == 1).all()
    assert (emap.last_update_s[emap.known] == 1.0).all()
    assert np.isnan(emap.variance[~emap.known]).all()
    assert stats.dirty_ij == (i.min(), j.min(), i.max(), j.max())


def test_pose_transform_puts_points_where_the_rotation_says() -> None:
    emap = small_map()
    rot = quat_to_rotation(yaw_to_quat(np.pi / 2))  # sensor x axis points to map +y
    t = np.array([3.0, 4.0, 0.5])
    emap.fuse(np.array([[2.05, 0.0, -0.3]]), rot, t, 0.0)  # 2.05 m ahead -> map (3, 6.05)
    j, i = np.argwhere(emap.known)[0]
    assert (i, j) == (30, 60)
    assert emap.elevation[60, 30] == pytest.approx(0.2, abs=1e-5)


def test_cell_measurement_is_max_or_configured_quantile() -> None:
    t = np.array([5.0, 5.0, 0.5])
    zs = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    world = np.column_stack([np.full(5, 6.05), np.full(5, 5.05), zs])
    emap = small_map()
    emap.fuse(world - t, EYE, t, 0.0)
    assert emap.elevation[50, 60] == pytest.approx(0.5, abs=1e-6)
    emap_med = small_map(cell_height_quantile=0.5)
    emap_med.fuse(world - t, EYE, t, 0.0)
    assert emap_med.elevation[50, 60] == pytest.approx(0.3, abs=1e-6)


def test_kalman_fusion_weights_by_range_dependent_variance() -> None:
    cfg = dict(sensor_noise_k=1e-3, sensor_noise_floor_m2=1e-4, mahalanobis_gate=100.0)
    emap = small_map(**cfg)
    near = np.array([6.0, 5.05, 0.5])     # cell (60, 50) centre is 0.05 m away in x
    far = np.array([0.55, 5.05, 0.5])
    target = np.array([[6.05, 5.05, 0.10]])
    emap.fuse(target - near, EYE, near, 0.0)
    r2_near = float(np.sum((target - near) ** 2))
    v_near = 1e-3 * r2_near + 1e-4
    assert emap.variance[50, 60] == pytest.approx(v_near, rel=1e-4)
    target2 = np.array([[6.05, 5.05, 0.20]])
    emap.fuse(target2 - far, EYE, far, 1.0)
    v_far = 1e-3 * float(np.sum((target2 - far) ** 2)) + 1e-4
    expected_h = (0.10 * v_far + 0.20 * v_near) / (v_near + v_far)
    assert emap.elevation[50, 60] == pytest.approx(expected_h, abs=1e-5)
    assert emap.variance[50, 60] == pytest.approx(v_near * v_far / (v_near + v_far), rel=1e-4)
    assert emap.observation_count[50, 60] == 2
    assert expected_h < 0.15  # the near (more certain) measurement dominates


def test_higher_outlier_raises_cell_lower_is_gated_then_reset() -> None:
    emap = small_map(reset_after_strikes=3)
    t = np.array([5.0, 5.0, 0.8])
    ij = [(60, 50)]
    for k in range(3):
        emap.fuse(cell_centres_cloud(ij, 0.1, t), EYE, t, float(k))
    assert emap.elevation[50, 60] == pytest.approx(0.1, abs=1e-4)
    stats = emap.fuse(cell_centres_cloud(ij, 0.6, t), EYE, t, 3.0)  # something appeared
    assert stats.n_cells_raised == 1 and emap.elevation[50, 60] == pytest.approx(0.6, abs=1e-5)
    # It went away: the sensor (0.8 m) looks down into the cell, so lower returns contradict.
    for k in range(2):
        stats = emap.fuse(cell_centres_cloud(ij, 0.1, t), EYE, t, 4.0 + k)
        assert stats.n_cells_gated == 1 and emap.elevation[50, 60] == pytest.approx(0.6, abs=1e-5)
    stats = emap.fuse(cell_centres_cloud(ij, 0.1, t), EYE, t, 6.0)
    assert stats.n_cells_reset == 1 and emap.elevation[50, 60] == pytest.approx(0.1, abs=1e-5)


def test_wall_seen_lower_from_below_keeps_its_height() -> None:
    """A sensor below the wall top sees lower parts of the wall as it comes closer: no reset."""
    emap = small_map(reset_after_strikes=2)
    t = np.array([5.0, 5.0, 0.3])
    emap.fuse(cell_centres_cloud([(60, 50)], 1.0, t), EYE, t, 0.0)
    for k in range(10):
        stats = emap.fuse(cell_centres_cloud([(60, 50)], 0.5, t), EYE, t, 1.0 + k)
        assert stats.n_cells_gated == 1
    assert emap.elevation[50, 60] == pytest.approx(1.0, abs=1e-5)


def test_bad_scans_are_rejected_and_leave_the_map_intact() -> None:
    emap = small_map()
    t = np.array([5.0, 5.0, 0.5])
    emap.fuse(cell_centres_cloud([(60, 50), (61, 50)], 0.1, t), EYE, t, 10.0)
    snap = snapshot(emap)
    good = cell_centres_cloud([(62, 50)], 0.1, t)
    bad_r = EYE.copy()
    bad_r[0, 0] = np.nan
    cases = {
        "empty cloud": (np.empty((0, 3)), EYE, t, 11.0),
        "out-of-order": (good, EYE, t, 9.0),
        "rotation": (good, bad_r, t, 11.0),
        "rotation not orthonormal": (good, 2 * EYE, t, 11.0),
        "translation": (good, EYE, np.array([np.inf, 0, 0]), 11.0),
        "stamp": (good, EYE, t, float("nan")),
        "all NaN": (np.full((5, 3), np.nan), EYE, t, 11.0),
    }
    for name, (pts, rot, trans, stamp) in cases.items():
        stats = emap.fuse(pts, rot, trans, stamp)
        assert stats.rejected, name
        assert_unchanged(emap, snap)
    assert emap.scans_rejected == len(cases) and emap.scans_fused == 1
    with pytest.raises(ValueError, match="shape"):
        emap.fuse(np.zeros((4, 2)), EYE, t, 11.0)
    assert_unchanged(emap, snap)


def test_invalid_points_are_dropped_and_counted_rest_fused() -> None:
    emap = small_map(max_height_above_sensor_m=2.0, min_point_z_m=-0.5, min_range_m=0.4, max_range_m=20.0)
    t = np.array([5.0, 5.0, 0.5])
    good = cell_centres_cloud([(70, 50), (71, 50)], 0.1, t)
    pts = np.vstack([
        good,
        [[np.nan, 0, 0], [np.inf, 1, 0], [1, -np.inf, 0]],          # non-finite
        [[0.1, 0.1, 0.0], [25.0, 0.0, 0.0]],                        # too close, too far
        [[2.0, 0.0, 2.6], [2.0, 0.0, -1.2]],                        # above reach, below ground
        [[-6.0, 0.0, -0.4], [0.0, 7.0, -0.4]],                      # outside the map
    ])
    stats = emap.fuse(pts, EYE, t, 0.0)
    assert (stats.n_nonfinite, stats.n_out_of_range, stats.n_height_rejected, stats.n_outside_map) == (3, 2, 2, 2)
    assert stats.n_used == 2 and emap.known.sum() == 2
    assert emap.known[50, 70] and emap.known[50, 71]


def test_all_zero_points_are_no_returns_even_without_a_minimum_range() -> None:
    """ouster-ros sends (0, 0, 0) for no return: it must never be fused as a hit at the sensor."""
    emap = small_map(max_height_above_sensor_m=2.0, min_point_z_m=-0.5, min_range_m=0.0, max_range_m=20.0)
    t = np.array([5.0, 5.0, 0.5])
    good = cell_centres_cloud([(70, 50)], 0.1, t)
    pts = np.vstack([good, np.zeros((4, 3)), [[np.nan, np.nan, np.nan]]])
    stats = emap.fuse(pts, EYE, t, 0.0)
    assert (stats.n_no_return, stats.n_nonfinite, stats.n_out_of_range) == (5, 1, 0)
    assert stats.n_used == 1 and emap.known.sum() == 1


def test_config_validation_names_the_field() -> None:
    with pytest.raises(ValueError, match="cells"):
        ElevationMap(ElevationMapConfig(cells=0))
    with pytest.raises(ValueError, match="cell_height_quantile"):
        ElevationMap(ElevationMapConfig(cell_height_quantile=1.5))
    with pytest.raises(ValueError, match="max_range_m"):
        ElevationMap(ElevationMapConfig(min_range_m=5.0, max_range_m=1.0))


def test_many_scans_fuse_to_true_plane_with_noise() -> None:
    rng = np.random.default_rng(3)
    emap = small_map(min_range_m=0.0)
    for k in range(20):
        t = np.array([5.0 + 0.05 * k, 5.0, 0.5])
        xy = rng.uniform(3.0, 7.0, (3000, 2))
        world = np.column_stack([xy, 0.15 + 0.01 * rng.standard_normal(len(xy))])
        assert emap.fuse(world - t, EYE, t, float(k)).rejected == ""
    known = emap.known
    # Max-of-cell has a small positive bias (about the noise sigma); the map stays within 3 cm.
    assert np.abs(emap.elevation[known] - 0.15).mean() < 0.03
    assert np.nanmax(emap.variance) < 4e-4
