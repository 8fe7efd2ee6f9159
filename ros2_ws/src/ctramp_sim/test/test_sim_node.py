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
    from ctramp_common.conversions import heightmap_from_msg, pointcloud2_to_xyz
    from ctramp_common.qos import MAP_QOS, ODOM_QOS, SENSOR_QOS

    proc = spawn(NODE + ["-p", "num_robots:=2", "-p", "seed:=1", "-p", "real_time_factor:=2.0"], name="sim")
    got: dict[str, list] = {}

    def keep(topic):
        return lambda msg: got.setdefault(topic, []).append(msg)

    node = ros_node.node
    subs = [(Clock, "/clock", 10), (Odometry, "/robot1/odom", ODOM_QOS), (Odometry, "/robot2/odom", SENSOR_QOS),
            (PointCloud2, "/robot1/points", SENSOR_QOS), (PointCloud2, "/robot2/points", SENSOR_QOS),
            (PoseStamped, "/robot1/lidar_pose", SENSOR_QOS), (HeightMap, "/world/ground_truth", MAP_QOS)]
    # robot1's odometry as Nav2 subscribes to it (reliable), robot2's as the stack does (best effort)
    for msg_type, topic, qos in subs:
        node.create_subscription(msg_type, topic, keep(topic), qos)
    cmd_pub = node.create_publisher(Twist, "/robot1/cmd_vel", 10)
    topics = [t for _, t, _ in subs]
    ok = ros_node.spin_until(lambda: all(len(got.get(t, [])) >= 2 or (t == "/world/ground_truth" and t in got)
                                         for t in topics), timeout_s=60.0)
    assert ok, f"missing {[t for t in topics if t not in got]}; log: {proc.log_path.read_text()[-2000:]}"

    truth = heightmap_from_msg(got["/world/ground_truth"][0])
    assert truth.elevation.shape == (256, 256) and truth.frame_id == "map"
    cloud = got["/robot1/points"][-1]
    assert cloud.header.frame_id == "robot1/lidar"
    xyz = pointcloud2_to_xyz(cloud)
    assert 1000 < len(xyz) <= 5760 and np.isfinite(xyz).all()
    odom = got["/robot1/odom"][-1]
    assert odom.header.frame_id == "map" and odom.child_frame_id == "robot1/base_link"
    assert got["/robot1/lidar_pose"][-1].header.frame_id == "map"
    assert got["/clock"][-1].clock.sec >= 0
    assert ros_node.spin_until(lambda: all(len(got[f"/{r}/points"]) >= 5 for r in ("robot1", "robot2")),
                               timeout_s=30.0)
    # lidar_stagger (default): each robot scans at 10 Hz; robot2 of 2 starts 2 of the 5 ticks later
    stamps = {r: [t for m in got[f"/{r}/points"] if (t := m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec) > 0.03]
              for r in ("robot1", "robot2")}   # the first tick (0.021 s) scans the robots that start at 0
    for r, offset_s in (("robot1", 0.0), ("robot2", 0.04)):
        periods = (np.array(stamps[r]) - offset_s) / 0.1   # whole periods after the robot's phase
        assert np.allclose(periods, np.round(periods), atol=0.05), (r, stamps[r])   # stamps: physics steps (1/240 s)
        assert (np.diff(np.round(periods)) >= 1).all(), (r, stamps[r])   # best effort may drop one, never doubles

    assert ros_node.wait_for_subscriber("/robot1/cmd_vel")
    bad = Twist()
    bad.linear.x = math.nan

    def warned():   # ignored with a warning, never a crash; repeated: a first message can precede matching
        cmd_pub.publish(bad)
        return "non-finite" in proc.log_path.read_text()

    assert ros_node.spin_until(warned, timeout_s=30.0)
    go = Twist()
    go.linear.x = 1.0

    def moving():
        cmd_pub.publish(go)
        return got["/robot1/odom"][-1].twist.twist.linear.x > 0.5

    assert ros_node.spin_until(moving, timeout_s=30.0)
    assert proc.poll() is None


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
