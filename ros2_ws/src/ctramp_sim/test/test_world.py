"""pybullet world: heightfield alignment, driving, collisions, API contract."""
import numpy as np
import pytest

from ctramp_sim.jackal import URDF_PATH, JackalSpec, jackal_urdf, skid_steer_wheel_speeds
from ctramp_sim.terrain import Terrain, TerrainConfig, generate_terrain
from ctramp_navigation.traversability import largest_traversable_region, sample_points
from ctramp_sim.world import SimWorld


@pytest.fixture(scope="module")
def terrain():
    return generate_terrain(TerrainConfig(), 3)


def test_committed_urdf_matches_generator():
    assert URDF_PATH.read_text() == jackal_urdf(JackalSpec())


def test_skid_steer_kinematics():
    left, right = skid_steer_wheel_speeds(1.0, 0.0)
    assert left == right == pytest.approx(1.0 / 0.098)
    left, right = skid_steer_wheel_speeds(0.0, 1.0)
    assert left == pytest.approx(-right) and right == pytest.approx(0.188 / 0.098)


@pytest.mark.parametrize("target", ["heightfield", "mesh"])
def test_vertical_rays_return_array_heights(terrain, target):
    """Catches transposition and flips: the terrain is asymmetric and edges are included."""
    ny, nx = terrain.shape
    res = terrain.resolution_m
    rng = np.random.default_rng(1)
    cells = np.array([[0, 0], [nx - 1, 0], [nx - 1, ny - 1], [0, ny - 1], [nx - 1, 17], [40, 0], [nx - 1, 200]]
                     + rng.integers(1, nx - 1, (40, 2)).tolist())  # (i, j)
    xy = (cells + 0.5) * res
    # Nudge edge points inward by 2 mm: a ray exactly on the heightfield's border may miss it.
    xy = np.clip(xy, 0.5 * res + 0.002, (np.array([nx, ny]) - 0.5) * res - 0.002)
    with SimWorld(terrain, [(5.0, 5.0, 0.0)]) as world:
        z = world.cast_down(xy, target)
    expected = terrain.heights[cells[:, 1], cells[:, 0]]
    assert not np.isnan(z).any()
    np.testing.assert_allclose(z, expected, atol=0.01)
    assert np.abs(z - terrain.heights[cells[:, 0], cells[:, 1]]).max() > 0.05  # transposed would differ


def test_robot_rests_on_terrain(terrain):
    region = largest_traversable_region(terrain)
    xy = sample_points(region, 3, 4.0, np.random.default_rng(0), terrain.resolution_m)
    with SimWorld(terrain, [(x, y, 0.3) for x, y in xy]) as world:
        world.step_for(1.0)
        for k, (x, y) in enumerate(xy):
            pose = world.robot_pose(k)
            assert np.hypot(pose.position[0] - x, pose.position[1] - y) < 0.05
            assert pose.position[2] - terrain.height_at(x, y) == pytest.approx(0.098, abs=0.02)
            assert pose.yaw == pytest.approx(0.3, abs=0.05)


def test_drives_5_m_in_5_s_at_1_m_s():
    with SimWorld(Terrain.flat(), [(5.0, 15.0, np.pi / 2)]) as world:
        world.step_for(0.5)
        start = world.robot_pose(0).position.copy()
        world.set_cmd_vel(0, 1.0, 0.0)
        world.step_for(5.0)
        travelled = np.linalg.norm(world.robot_pose(0).position[:2] - start[:2])
        assert travelled == pytest.approx(5.0, rel=0.10)
        twist = world.robot_twist(0)
        assert twist.linear_body[0] == pytest.approx(1.0, abs=0.1)  # body frame, though heading +y
        assert world.sim_time_s == pytest.approx(5.5)


def test_turns_in_commanded_direction():
    with SimWorld(Terrain.flat(), [(15.0, 15.0, 0.0)]) as world:
        world.set_cmd_vel(0, 0.5, 0.8)
        world.step_for(1.0)
        yaws = []
        for _ in range(20):
            world.step_for(0.1)
            yaws.append(world.robot_pose(0).yaw)
        rate = np.mean(np.diff(np.unwrap(yaws))) / 0.1
        assert 0.4 < rate < 1.3


def test_does_not_drive_through_terrain_obstacle():
    n, res = 128, 30.0 / 128
    h = np.zeros((n, n), np.float32)
    wall = slice(int(10.0 / res), int(11.0 / res))  # obstacle cells spanning x = 10 .. 11 m
    h[:, wall] = 0.7
    terrain = Terrain(h, h > 0.6, np.zeros_like(h), res)
    with SimWorld(terrain, [(7.0, 15.0, 0.0)]) as world:
        world.set_cmd_vel(0, 1.5, 0.0)
        world.step_for(6.0)
        x = world.robot_pose(0).position[0]
    assert 8.5 < x < 10.0 - 0.2


def test_robots_collide_with_each_other_and_boxes():
    with SimWorld(Terrain.flat(), [(10.0, 15.0, 0.0), (13.0, 15.0, np.pi), (10.0, 10.0, 0.0)]) as world:
        world.add_box((13.0, 10.0, 0.3), (0.25, 1.0, 0.3))  # face at x = 12.75
        for k in range(3):
            world.set_cmd_vel(k, 1.0, 0.0)
        closest = np.inf
        for _ in range(40):
            world.step_for(0.1)
            a, b = world.robot_pose(0).position, world.robot_pose(1).position
            closest = min(closest, np.hypot(*(a - b)[:2]))
        assert closest > 0.4  # chassis are 0.508 m long: no interpenetration
        assert world.robot_pose(2).position[0] < 12.75 - 0.2


def test_api_contract():
    with SimWorld(Terrain.flat(), [(15.0, 15.0, 0.0)]) as world:
        assert world.num_robots == 1
        with pytest.raises(ValueError):
            world.set_cmd_vel(0, float("nan"), 0.0)
        assert world.set_cmd_vel(0, 50.0, -30.0) == (2.0, -4.0)
        for _ in range(20):
            world.step_for(0.05)
        assert world.sim_time_s == pytest.approx(1.0, abs=1e-9)
        odom = world.odometry(0)
        assert odom.stamp_s == world.sim_time_s
        assert odom.pose.quaternion_xyzw.shape == (4,)
        position, rotation = world.sensor_pose(0)
        np.testing.assert_allclose(position, odom.pose.position + rotation @ np.array(JackalSpec().lidar_offset_m))
    with pytest.raises(ValueError):
        SimWorld(Terrain.flat(), [(1.0, 1.0, 0.0)] * 7)


def test_scan_phases_spread_the_robots_over_the_lidar_period() -> None:
    from ctramp_sim.sim_config import scan_phase_s

    tick = 0.02   # 50 Hz odometry, 10 Hz LiDAR: 5 ticks per period
    assert [round(scan_phase_s(k, 6, 0.1, tick, True) / tick) for k in range(6)] == [0, 0, 1, 2, 3, 4]
    assert [round(scan_phase_s(k, 2, 0.1, tick, True) / tick) for k in range(2)] == [0, 2]
    assert scan_phase_s(0, 1, 0.1, tick, True) == 0.0
    assert all(scan_phase_s(k, 6, 0.1, tick, False) == 0.0 for k in range(6))
