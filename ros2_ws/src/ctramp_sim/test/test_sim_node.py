"""Sim node end to end: topics reach another process; bad parameters fail at start-up."""
import math

import numpy as np
import pytest

pytestmark = pytest.mark.ros

NODE = ["python", "-m", "ctramp_sim.sim_node", "--ros-args"]


def test_publishes_all_topics_and_obeys_cmd_vel(ros_node, spawn):
    from geometry_msgs.msg import PoseStamped, Twist
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import PointCloud2

    from ctramp_msgs.msg import HeightMap
    from ctramp_sim.ros_conversions import LATCHED_MAP_QOS, SENSOR_QOS, heightmap_from_msg, pointcloud2_to_xyz

    proc = spawn(NODE + ["-p", "num_robots:=2", "-p", "seed:=1", "-p", "real_time_factor:=2.0"], name="sim")
    got: dict[str, list] = {}

    def keep(topic):
        return lambda msg: got.setdefault(topic, []).append(msg)

    node = ros_node.node
    subs = [(Clock, "/clock", 10), (Odometry, "/robot1/odom", SENSOR_QOS), (Odometry, "/robot2/odom", SENSOR_QOS),
            (PointCloud2, "/robot1/points", SENSOR_QOS), (PointCloud2, "/robot2/points", SENSOR_QOS),
            (PoseStamped, "/robot1/lidar_pose", SENSOR_QOS), (HeightMap, "/world/ground_truth", LATCHED_MAP_QOS)]
    for msg_type, topic, qos in subs:
        node.create_subscription(msg_type, topic, keep(topic), qos)
    cmd_pub = node.create_publisher(Twist, "/robot1/cmd_vel", 10)
    topics = [t for _, t, _ in subs]
    ok = ros_node.spin_until(lambda: all(len(got.get(t, [])) >= 2 or (t == "/world/ground_truth" and t in got)
                                         for t in topics), timeout_s=60.0)
    assert ok, f"missing {[t for t in topics if t not in got]}; log: {proc.log_path.read_text()[-2000:]}"

    truth = heightmap_from_msg(got["/world/ground_truth"][0])
    assert truth.data.shape == (256, 256) and truth.frame_id == "map"
    cloud = got["/robot1/points"][-1]
    assert cloud.header.frame_id == "robot1/lidar"
    xyz = pointcloud2_to_xyz(cloud)
    assert 1000 < len(xyz) <= 5760 and np.isfinite(xyz).all()
    odom = got["/robot1/odom"][-1]
    assert odom.header.frame_id == "map" and odom.child_frame_id == "robot1/base_link"
    assert got["/robot1/lidar_pose"][-1].header.frame_id == "map"
    assert got["/clock"][-1].clock.sec >= 0

    assert ros_node.wait_for_subscriber("/robot1/cmd_vel")
    bad = Twist()
    bad.linear.x = math.nan
    cmd_pub.publish(bad)  # ignored with a warning, never a crash
    go = Twist()
    go.linear.x = 1.0

    def moving():
        cmd_pub.publish(go)
        return got["/robot1/odom"][-1].twist.twist.linear.x > 0.5

    assert ros_node.spin_until(moving, timeout_s=30.0)
    assert proc.poll() is None
    assert "non-finite" in proc.log_path.read_text()


@pytest.mark.parametrize("args, name", [
    (["-p", "size_m:=-5.0"], "size_m"),
    (["-p", "num_robots:=7"], "num_robots"),
    (["-p", "num_robots:=6", "-p", "start_separation_m:=25.0"], "num_robots"),
    (["-p", "terrain_file:=/nonexistent/terrain.png"], "terrain_file"),
    (["-p", "start_poses:=[-3.0, 15.0, 0.0]"], "start_poses"),
])
def test_invalid_parameters_exit_non_zero_naming_the_parameter(spawn, args, name):
    proc = spawn(NODE + args, name="bad")
    assert proc.wait(timeout=60) != 0
    assert f"'{name}'" in proc.log_path.read_text()


def test_start_inside_obstacle_is_rejected(spawn):
    from ctramp_sim.terrain import TerrainConfig, generate_terrain

    t = generate_terrain(TerrainConfig(), 0)
    j, i = np.argwhere(t.obstacle_mask)[len(np.argwhere(t.obstacle_mask)) // 2]
    x, y = (i + 0.5) * t.resolution_m, (j + 0.5) * t.resolution_m
    proc = spawn(NODE + ["-p", "seed:=0", "-p", f"start_poses:=[{x:.3f}, {y:.3f}, 0.0]"], name="obstacle")
    assert proc.wait(timeout=60) != 0
    assert "'start_poses'" in proc.log_path.read_text()


# ---------------------------------------------------------------- ros_conversions (no rclpy.init needed)
def test_pointcloud_round_trip_and_foreign_layout():
    from sensor_msgs.msg import PointField

    from ctramp_sim.ros_conversions import pointcloud2_to_xyz, xyz_to_pointcloud2

    pts = np.random.default_rng(0).normal(size=(100, 3)).astype(np.float32)
    msg = xyz_to_pointcloud2(pts, 12.5, "robot1/lidar")
    assert msg.point_step == 12 and msg.width == 100 and len(msg.data) == 1200
    np.testing.assert_array_equal(pointcloud2_to_xyz(msg), pts)
    # A cloud with x, y, z, intensity (16-byte points) as other drivers publish.
    rec = np.zeros(100, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("i", "<f4")])
    rec["x"], rec["y"], rec["z"] = pts.T
    msg.fields = list(msg.fields) + [PointField(name="intensity", offset=12, datatype=PointField.FLOAT32, count=1)]
    msg.point_step, msg.row_step, msg.data = 16, 1600, rec.tobytes()
    np.testing.assert_array_equal(pointcloud2_to_xyz(msg), pts)


def test_grid_and_pose_conversions():
    from ctramp_sim import ros_conversions as conv
    from ctramp_sim.odometry import quaternion_to_rotation

    h = np.arange(12, dtype=np.float32).reshape(3, 4) / 10
    h[1, 2] = np.nan
    msg = conv.heightmap_to_msg(h, 0.5, 3.25, variance=h * 0 + 0.1)
    assert (msg.width, msg.height) == (4, 3) and msg.data[1 * 4 + 2] != msg.data[1 * 4 + 2]  # NaN at j=1, i=2
    back = conv.heightmap_from_msg(msg)
    np.testing.assert_array_equal(back.data, h)
    assert back.confidence is None and back.stamp_s == pytest.approx(3.25)
    occ = conv.heights_to_occupancy(h)
    assert occ[1, 2] == -1 and occ[2, 3] == 100 and occ[0, 1] == 10
    np.testing.assert_array_equal(conv.occupancy_from_msg(conv.occupancy_to_msg(occ, 0.5, 0.0)), occ)
    np.testing.assert_allclose(conv.occupancy_to_heights(occ)[0, 1], 0.1, atol=1e-6)
    for yaw in (0.0, 1.0, 3.0, -2.5):
        q = np.array([0.1, -0.2, np.sin(yaw / 2), np.cos(yaw / 2)])
        q /= np.linalg.norm(q)
        q2 = conv.rotation_to_quaternion(quaternion_to_rotation(q))
        assert min(np.abs(q2 - q).max(), np.abs(q2 + q).max()) < 1e-9
    odom = conv.odometry_msg(1.5, "map", "robot1/base_link", np.ones(3), np.array([0, 0, 0, 1.0]),
                             np.array([1.0, 0, 0]), np.zeros(3))
    assert odom.twist.twist.linear.x == 1.0 and conv.stamp_from_msg(odom.header.stamp) == pytest.approx(1.5)
