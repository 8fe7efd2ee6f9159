"""The column ("horizon") ray caster against pybullet's rays (SimWorld ray_caster="pybullet").

Per ray: the same hit / no hit and, for hits, the same range within 5 cm. Level sensors are
exact up to rounding (flat ground and rough terrain with obstacles); a tilted sensor fans the
beams of one azimuth out of their shared track, which the caster corrects ray by ray, so the
bounds there are the measured ones with a margin. A static box and other robots are in the
scene of the last tests (rays hitting robots are compared separately: chassis box only,
pybullet also sees the wheels)."""
from __future__ import annotations

import numpy as np
import pytest

from ctramp_common.transforms import quat_to_rotation, quaternion_multiply, yaw_to_quat
from ctramp_navigation.traversability import largest_traversable_region, sample_points
from ctramp_sim.heightfield_raycast import NO_HIT, TERRAIN
from ctramp_sim.horizon_raycast import HorizonRayCaster
from ctramp_sim.lidar import LidarConfig, LidarModel
from ctramp_sim.terrain import Terrain, TerrainConfig, generate_terrain
from ctramp_sim.world import SimWorld

RANGE_TOL_M = 0.05
CFG = LidarConfig(range_noise_sigma_m=0.0)


def rotation(yaw: float, tilt: float, tilt_axis: float) -> np.ndarray:
    """Yaw, then a tilt about the horizontal axis at angle tilt_axis (sensor -> map)."""
    axis = np.sin(tilt / 2) * np.array([np.cos(tilt_axis), np.sin(tilt_axis), 0.0])
    return quat_to_rotation(quaternion_multiply(np.r_[axis, np.cos(tilt / 2)], yaw_to_quat(yaw)))


def compare(world: SimWorld, caster: HorizonRayCaster, position: np.ndarray, rot: np.ndarray,
            boxes: list = (), box_bodies: tuple[int, ...] = (),
            cfg: LidarConfig = CFG) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(agree (N,) bool, compared (N,) bool, |range difference| of rays both hit) for one scan."""
    lidar = LidarModel(cfg)
    starts, ends = lidar.world_rays(position, rot)
    world._sync_proxies()
    bodies, fractions = world._cast(starts, ends)
    kind, ours = caster.cast(position, lidar.directions @ rot.T, cfg.min_range_m, cfg.max_range_m, boxes)
    span = cfg.max_range_m - cfg.min_range_m
    ref = np.select([bodies == world.ray_mesh_body, bodies == -1] + [bodies == b for b in box_bodies],
                    [TERRAIN, NO_HIT] + [1 + i for i in range(len(box_bodies))], -2)
    compared = ref != -2                                    # not a robot proxy
    both = (kind == ref) & (kind != NO_HIT)
    agree = (kind == ref) & ((kind == NO_HIT) | (np.abs(ours - fractions) * span < RANGE_TOL_M))
    return agree, compared, np.abs(ours - fractions)[both & compared] * span


@pytest.fixture(scope="module")
def rough():
    terrain = generate_terrain(TerrainConfig(), 5)
    xy = sample_points(largest_traversable_region(terrain), 6, 2.0, np.random.default_rng(5), terrain.resolution_m)
    world = SimWorld(terrain, [(1.0, 1.0, 0.0)], CFG)       # its robot out of the way, in a corner
    yield terrain, world, HorizonRayCaster(terrain.heights, terrain.resolution_m, CFG.channels), xy
    world.close()


def sensor_at(terrain: Terrain, x: float, y: float, height_m: float = 0.45) -> np.ndarray:
    i, j = int(x / terrain.resolution_m), int(y / terrain.resolution_m)
    return np.array([x, y, terrain.heights[j, i] + height_m])


def test_flat_ground_is_exact() -> None:
    cfg = TerrainConfig(cells=128, size_m=15.0)
    heights = np.zeros((128, 128), np.float32)
    heights[60:70, 80:90] = 0.7                              # one block, seen from the side
    terrain = Terrain(heights, np.zeros_like(heights, bool), np.zeros_like(heights), cfg.size_m / cfg.cells, 0, cfg)
    with SimWorld(terrain, [(1.0, 1.0, 0.0)], CFG) as world:
        caster = HorizonRayCaster(heights, terrain.resolution_m, CFG.channels)
        agree, compared, diff = compare(world, caster, np.array([7.5, 7.5, 0.45]), rotation(0.3, 0.0, 0.0))
        assert agree[compared].mean() >= 0.999
        assert np.median(diff) < 1e-3 and diff.max() < 0.01
        # A field of view wider than the slope keys (beams steeper than 76 deg are marched).
        wide = LidarConfig(range_noise_sigma_m=0.0, vertical_fov_deg=170.0)
        agree, compared, _ = compare(world, caster, np.array([7.5, 7.5, 0.45]), rotation(0.3, 0.0, 0.0), cfg=wide)
        assert agree[compared].mean() >= 0.99
        # Off the grid, looking in (a robot that drove over the edge): the per-ray march.
        agree, compared, _ = compare(world, caster, np.array([-1.0, 6.0, 0.45]), rotation(0.3, 0.0, 0.0))
        assert agree[compared].mean() >= 0.97


def test_level_sensor_on_rough_terrain_matches_pybullet(rough) -> None:
    terrain, world, caster, xy = rough
    for k, (x, y) in enumerate(xy):
        agree, compared, diff = compare(world, caster, sensor_at(terrain, x, y), rotation(0.9 * k, 0.0, 0.0))
        print(f"level, pose {k}: {agree[compared].mean():.4f} of rays agree, median |range diff| {np.median(diff):.1e} m")
        assert agree[compared].mean() >= 0.995, (k, agree[compared].mean())
        assert np.median(diff) < 2e-3
    assert caster.own_track_rays <= 10          # a level sensor's beams stay on their track


@pytest.mark.parametrize("tilt_deg, min_agree", [(3.0, 0.99), (6.0, 0.98), (10.0, 0.97)])
def test_tilted_sensor_matches_pybullet(rough, tilt_deg: float, min_agree: float) -> None:
    terrain, world, caster, xy = rough
    rng = np.random.default_rng(int(tilt_deg))
    for x, y in xy:
        rot = rotation(rng.uniform(0, 2 * np.pi), np.radians(tilt_deg), rng.uniform(0, 2 * np.pi))
        agree, compared, _ = compare(world, caster, sensor_at(terrain, x, y), rot)
        print(f"tilt {tilt_deg:.0f} deg: {agree[compared].mean():.4f} of rays agree ({caster.own_track_rays} on own tracks)")
        assert agree[compared].mean() >= min_agree, (x, y, agree[compared].mean())
    assert caster.own_track_rays > 0            # the tilt path was exercised


def test_box_and_robots_in_the_world(rough) -> None:
    """SimWorld(ray_caster="horizon"): a box and other robots in view, settled (a little tilted)."""
    terrain, _, _, xy = rough
    starts = [(x, y, 0.7 * k) for k, (x, y) in enumerate(xy[:4])]
    box_at = ([xy[0][0] + 2.0, xy[0][1] + 0.5, 0.6], [0.3, 0.5, 0.6], 0.4)
    with SimWorld(terrain, starts, CFG) as ref, SimWorld(terrain, starts, CFG, ray_caster="horizon") as ours:
        box = ref.add_box(*box_at)
        ours.add_box(*box_at)
        for _ in range(120):
            ref.step()
            ours.step()
        caster = ours._heightfield
        for k in range(ref.num_robots):
            position, rot = ref.sensor_pose(k)
            agree, compared, _ = compare(ref, caster, position, rot, [ref._boxes[0][1:]], (box,))
            print(f"world, robot {k}: {agree[compared].mean():.4f} of rays agree")
            assert agree[compared].mean() >= 0.98, (k, agree[compared].mean())
        for a, b in zip(ref.scan_all(), ours.scan_all()):
            n_ref, n_ours = len(a.points_sensor), len(b.points_sensor)
            assert abs(n_ours - n_ref) <= 0.03 * n_ref, (n_ref, n_ours)
            assert np.linalg.norm(b.points_sensor, axis=1).min() >= 0.39   # nothing inside min_range
        p = ours.sensor_pose(0)
        kind, _ = caster.cast(p[0], LidarModel(CFG).directions @ p[1].T, CFG.min_range_m, CFG.max_range_m,
                              [ours._boxes[0][1:]])
        assert np.count_nonzero(kind == 1) > 20                          # the box is seen


def test_sensor_off_the_grid_and_bad_arguments() -> None:
    heights = np.zeros((32, 32), np.float32)
    caster = HorizonRayCaster(heights, 0.125, 2)
    d = np.array([[0.0, 0.0, -1.0], [np.cos(-0.1), 0.0, np.sin(-0.1)]])
    ranges = caster.cast_terrain(np.array([-1.0, 2.0, 0.2]), d, 0.1, 12.0)   # off the grid: marched
    assert np.isnan(ranges[0]) and ranges[1] == pytest.approx(0.2 / np.sin(0.1), abs=0.05)
    with pytest.raises(ValueError, match="whole tracks"):
        caster.cast_terrain(np.array([2.0, 2.0, 0.5]), d[:1], 0.1, 12.0)
    with pytest.raises(ValueError, match="channels"):
        HorizonRayCaster(heights, 0.125, 0)


@pytest.mark.parametrize("channels, fov_deg, pitch_deg, min_agree", [(32, 40.0, 0.0, 0.99), (64, 45.0, 10.0, 0.975),
                                                                      (32, 40.0, 20.0, 0.965)])
def test_denser_and_pitched_sensors_match_pybullet(rough, channels: int, fov_deg: float, pitch_deg: float,
                                                   min_agree: float) -> None:
    """32 and 64 rings, mounted level or pitched front down (LidarConfig.mount_pitch_deg, up to the
    horizon caster's MAX_MOUNT_PITCH_DEG) 0.6 m above the ground, on a robot tilted 3 deg by the terrain;
    the bounds are the measured agreement with a margin, as for the tilted sensors above."""
    terrain, world, _, xy = rough
    cfg = LidarConfig(range_noise_sigma_m=0.0, channels=channels, vertical_fov_deg=fov_deg, mount_pitch_deg=pitch_deg)
    caster = HorizonRayCaster(terrain.heights, terrain.resolution_m, channels)
    rng = np.random.default_rng(channels)
    for x, y in xy[:3]:
        yaw = rng.uniform(0, 2 * np.pi)
        base = rotation(yaw, np.radians(3.0), rng.uniform(0, 2 * np.pi))
        agree, compared, diff = compare(world, caster, sensor_at(terrain, x, y, 0.6), base @ cfg.mount_rotation,
                                        cfg=cfg)
        print(f"{channels} rings, pitch {pitch_deg:g} deg: {agree[compared].mean():.4f} of rays agree")
        assert len(agree) == channels * cfg.horizontal_steps
        assert agree[compared].mean() >= min_agree, (x, y, agree[compared].mean())
        assert np.median(diff) < 2e-3


def test_horizon_caster_refuses_steeper_mounts() -> None:
    from ctramp_sim.horizon_raycast import MAX_MOUNT_PITCH_DEG

    steep = LidarConfig(mount_pitch_deg=MAX_MOUNT_PITCH_DEG + 5.0)
    with pytest.raises(ValueError, match="horizon ray caster takes LiDAR mounts pitched at most 20 deg"):
        SimWorld(Terrain.flat(cells=64, size_m=8.0), [(4.0, 4.0, 0.0)], steep, ray_caster="horizon")
    with SimWorld(Terrain.flat(cells=64, size_m=8.0), [(4.0, 4.0, 0.0)], steep, ray_caster="heightfield") as world:
        assert len(world.scan(0).points_sensor) > 0          # the exact per-ray caster takes it
