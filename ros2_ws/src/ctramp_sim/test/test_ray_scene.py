"""A world on the same terrain takes the ray client a closed world handed back, and scans exactly
as a world with a fresh client does; open worlds never share one."""
import numpy as np

from ctramp_sim import ray_scene
from ctramp_sim.lidar import LidarConfig
from ctramp_sim.terrain import TerrainConfig, generate_terrain
from ctramp_sim.world import SimWorld

STARTS = [(8.0, 8.0, 0.3), (10.0, 8.5, 2.0)]


def _drive_and_scan(world: SimWorld) -> list[np.ndarray]:
    world.add_box([9.0, 10.0, 0.4], [0.3, 0.2, 0.4])
    world.set_cmd_vel(0, 0.8, 0.4)
    world.set_cmd_vel(1, 0.6, -0.3)
    points = []
    for _ in range(4):
        world.step_for(0.5)
        points += [scan.points_sensor for scan in world.scan_all()]
    return points


def test_the_next_world_on_the_terrain_reuses_the_client_and_scans_the_same():
    terrain = generate_terrain(TerrainConfig(), 11)
    lidar = LidarConfig(horizontal_steps=90)
    ray_scene.discard_spare()
    with SimWorld(terrain, STARTS, lidar) as first:
        fresh = _drive_and_scan(first)
        client = first._ray_client
    with SimWorld(terrain, STARTS, lidar) as second:
        assert second._ray_client == client                   # handed on, not rebuilt
        assert second.ray_mesh_body == first.ray_mesh_body
        reused = _drive_and_scan(second)
        with SimWorld(terrain, STARTS, lidar) as third:        # open at the same time: its own client
            assert third._ray_client != second._ray_client
    assert len(fresh) == len(reused) == 8
    for a, b in zip(fresh, reused):
        np.testing.assert_array_equal(a, b)


def test_another_terrain_gets_a_new_client_and_the_old_spare_is_disconnected():
    from ctramp_sim.pybullet_loader import pb
    ray_scene.discard_spare()
    with SimWorld(generate_terrain(TerrainConfig(), 1), STARTS[:1], LidarConfig(horizontal_steps=90)) as a:
        old = a._ray_client
    with SimWorld(generate_terrain(TerrainConfig(), 2), STARTS[:1], LidarConfig(horizontal_steps=90)) as b:
        assert b._ray_client != old
    assert not pb.isConnected(old)        # one spare per process
    ray_scene.discard_spare()
