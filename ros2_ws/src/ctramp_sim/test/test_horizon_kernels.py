"""The compiled horizon caster (horizon_kernels, numba) returns what the numpy path returns.

Random scans on rough terrain with obstacles: level sensors and sensors tilted up to 10 deg (the
tilted-ray path: neighbouring triangles, own tracks, with few and with more than
OWN_TRACKS_AT_ONCE such rays), 16 and 32 rings, static boxes and robot chassis boxes around the
sensor, sensors near the edge of the grid and off it, and a field of view wider than the slope
keys. The kernels repeat the numpy path's operations in the same float types, so the kinds and
terrain ranges come out identical; box fractions may differ in the last bit (the numpy path's
matrix product sums in its own order). The bound leaves room for a platform whose float library
rounds one operation differently: a beam grazing a crossing could then take the neighbouring one
(a few rays of a scan), which is why the assertion is 99.9 % of the rays within 1 mm, not all.
"""
from __future__ import annotations

import numpy as np
import pytest

from ctramp_common.transforms import quat_to_rotation, quaternion_multiply, yaw_to_quat
from ctramp_sim import horizon_kernels
from ctramp_sim.horizon_kernels import OWN_TRACKS_AT_ONCE
from ctramp_sim.horizon_raycast import KERNEL_ENV, HorizonRayCaster
from ctramp_sim.lidar import LidarConfig, LidarModel
from ctramp_sim.terrain import TerrainConfig, generate_terrain

pytestmark = pytest.mark.skipif(not horizon_kernels.COMPILED, reason="numba is not installed")
RANGE_TOL_M = 1e-3
_CASTERS: dict[tuple[int, int], list[HorizonRayCaster]] = {}    # (compiled, numpy) per terrain and ring count


def rotation(yaw: float, tilt: float, tilt_axis: float) -> np.ndarray:
    """Yaw, then a tilt about the horizontal axis at angle tilt_axis (sensor -> map)."""
    axis = np.sin(tilt / 2) * np.array([np.cos(tilt_axis), np.sin(tilt_axis), 0.0])
    return quat_to_rotation(quaternion_multiply(np.r_[axis, np.cos(tilt / 2)], yaw_to_quat(yaw)))


def random_boxes(rng: np.random.Generator, position: np.ndarray, count: int) -> list:
    """Boxes 0.5-6 m around the sensor: static obstacles (yawed) and chassis boxes (tilted)."""
    boxes = []
    for _ in range(count):
        bearing, dist = rng.uniform(0, 2 * np.pi), rng.uniform(0.5, 6.0)
        centre = position + np.array([dist * np.cos(bearing), dist * np.sin(bearing), rng.uniform(-0.5, 0.2)])
        rot = rotation(rng.uniform(0, 2 * np.pi), np.radians(rng.uniform(0, 8)), rng.uniform(0, 2 * np.pi))
        boxes.append((centre, rot, rng.uniform(0.1, 0.6, size=3)))
    return boxes


def compare(terrain, channels: int, position: np.ndarray, rot: np.ndarray, boxes: list,
            cfg: LidarConfig) -> tuple[np.ndarray, int, int]:
    """(agree per ray, own-track rays compiled, numpy) for one scan cast by both paths."""
    directions = LidarModel(cfg).directions @ rot.T
    key = (id(terrain), channels)
    if key not in _CASTERS:
        _CASTERS[key] = [HorizonRayCaster(terrain.heights, terrain.resolution_m, channels, compiled=compiled)
                         for compiled in (True, False)]
    casters = _CASTERS[key]
    (kc, fc), (kn, fn) = (c.cast(position, directions, cfg.min_range_m, cfg.max_range_m, boxes) for c in casters)
    span = cfg.max_range_m - cfg.min_range_m
    agree = (kc == kn) & ((kn == -1) | (np.abs(fc - fn) * span < RANGE_TOL_M))
    return agree, casters[0].own_track_rays, casters[1].own_track_rays


@pytest.fixture(scope="module")
def terrains():
    return [generate_terrain(TerrainConfig(), seed) for seed in (5, 11)]


@pytest.mark.parametrize("tilt_deg", [0.0, 1.0, 3.0, 6.0, 10.0])
def test_compiled_matches_numpy_on_random_scans(terrains, tilt_deg: float) -> None:
    rng = np.random.default_rng(int(10 * tilt_deg))
    agree, own, many_own = [], 0, 0
    for terrain in terrains:
        size = terrain.heights.shape[0] * terrain.resolution_m
        for k in range(8):
            channels = 16 if k % 4 else 32
            cfg = LidarConfig(range_noise_sigma_m=0.0, channels=channels,
                              vertical_fov_deg=30.0 if channels == 16 else 40.0)
            x, y = rng.uniform(0.2, size - 0.2, size=2) if k % 3 else rng.uniform(0.2, 1.5, size=2)   # some at the edge
            i, j = int(x / terrain.resolution_m), int(y / terrain.resolution_m)
            position = np.array([x, y, terrain.heights[j, i] + rng.uniform(0.3, 0.8)])
            rot = rotation(rng.uniform(0, 2 * np.pi), np.radians(tilt_deg), rng.uniform(0, 2 * np.pi))
            ok, own_c, own_n = compare(terrain, channels, position, rot, random_boxes(rng, position, k % 7), cfg)
            assert own_c == own_n
            agree.append(ok)
            own += own_c
            many_own += own_c > OWN_TRACKS_AT_ONCE
    share = np.concatenate(agree).mean()
    print(f"tilt {tilt_deg:g} deg: {share:.5f} of rays agree; {own} rays on their own track")
    assert share >= 0.999
    if tilt_deg >= 6.0:
        assert many_own > 0          # the two-pass own-track path ran
    if tilt_deg > 0:
        assert own > 0


def test_off_the_grid_and_wide_field_of_view(terrains) -> None:
    terrain = terrains[0]
    rng = np.random.default_rng(3)
    wide = LidarConfig(range_noise_sigma_m=0.0, vertical_fov_deg=170.0)
    for position, cfg in ((np.array([-0.8, 6.0, 0.5]), LidarConfig(range_noise_sigma_m=0.0)),   # off: the march
                          (np.array([12.0, 9.0, terrain.heights[76, 102] + 0.45]), wide)):      # steep beams: marched
        ok, _, _ = compare(terrain, 16, position, rotation(0.4, np.radians(2.0), 1.0), random_boxes(rng, position, 3),
                           cfg)
        assert ok.mean() >= 0.999


def test_kernel_selection(monkeypatch) -> None:
    heights = np.zeros((8, 8), np.float32)
    assert HorizonRayCaster(heights, 0.5, 4).compiled
    assert not HorizonRayCaster(heights, 0.5, 4, compiled=False).compiled
    monkeypatch.setenv(KERNEL_ENV, "numpy")
    assert not HorizonRayCaster(heights, 0.5, 4).compiled
    assert HorizonRayCaster(heights, 0.5, 4, compiled=True).compiled
    horizon_kernels.warm_up()
