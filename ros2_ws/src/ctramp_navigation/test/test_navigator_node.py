"""navigator_node end to end over DDS: odom + obstacle grid in, plan / cmd_vel / goal_status out."""
import json
import math

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import Twist  # noqa: E402
from nav_msgs.msg import OccupancyGrid, Odometry, Path  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from ctramp_common.conversions import heightmap_to_msg, occupancy_grid_msg  # noqa: E402
from ctramp_common.qos import MAP_QOS, ODOM_QOS
from ctramp_navigation.navigator_node import STATUS_QOS  # noqa: E402

NS = "/robot1"


def odom(x, y, yaw):
    m = Odometry()
    m.header.frame_id = "map"
    m.pose.pose.position.x, m.pose.pose.position.y = x, y
    m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return m


def collect(ros_node):
    got = {"plan": [], "cmd": [], "status": []}
    n = ros_node.node
    n.create_subscription(Path, f"{NS}/plan", got["plan"].append, MAP_QOS)
    n.create_subscription(Twist, f"{NS}/cmd_vel", got["cmd"].append, 10)
    n.create_subscription(String, f"{NS}/goal_status",
                          lambda m: got["status"].append(json.loads(m.data)), STATUS_QOS)
    return got


def test_node_plans_and_drives_towards_waypoint(ros_node, spawn):
    proc = spawn(["python", "-m", "ctramp_navigation.navigator_node", "--ros-args", "-r", f"__ns:={NS}",
                  "-p", "waypoints:=[8.0, 5.0, 2.0, 8.0]"], name="navigator")
    n = ros_node.node
    got = collect(ros_node)
    odom_pub = n.create_publisher(Odometry, f"{NS}/odom", ODOM_QOS)   # reliable, as the sim publishes
    map_pub = n.create_publisher(OccupancyGrid, f"{NS}/obstacles", MAP_QOS)
    assert ros_node.wait_for_subscriber(f"{NS}/obstacles", 30.0), proc.log_path.read_text()
    grid = np.zeros((100, 100), np.int8)
    grid[30:45, 50:53] = 100  # a block below the straight line
    map_pub.publish(occupancy_grid_msg(grid, 0.1, 0.0))
    pub_odom = n.create_timer(0.05, lambda: odom_pub.publish(odom(2.0, 5.0, 0.0)))
    assert ros_node.spin_until(lambda: got["plan"] and any(c.linear.x > 0.05 for c in got["cmd"]),
                               30.0), proc.log_path.read_text()
    plan = got["plan"][-1]
    assert plan.header.frame_id == "map"
    xy = np.array([(p.pose.position.x, p.pose.position.y) for p in plan.poses])
    assert np.allclose(xy[0], (2.0, 5.0)) and np.allclose(xy[-1], (8.0, 5.0))
    fwd = [c for c in got["cmd"] if c.linear.x > 0.05][-1]
    assert abs(fwd.angular.z) < 0.5  # heading roughly at the goal
    assert ros_node.spin_until(lambda: any(s["state"] == "active" for s in got["status"]), 10.0)
    s = [s for s in got["status"] if s["state"] == "active"][-1]
    assert s["goal_index"] == 0 and s["goal_xy"] == [8.0, 5.0] and s["num_waypoints"] == 2
    assert s["map"] == "obstacles"
    # a newer working map (predicted obstacles) takes over and blocks the line: replanned around
    work_pub = n.create_publisher(OccupancyGrid, f"{NS}/working_obstacles", MAP_QOS)
    assert ros_node.wait_for_subscriber(f"{NS}/working_obstacles", 30.0)
    wgrid = grid.copy()
    wgrid[40:60, 50:53] = 100
    n_plans = len(got["plan"])
    work_pub.publish(occupancy_grid_msg(wgrid, 0.1, 1.0))
    assert ros_node.spin_until(lambda: len(got["plan"]) > n_plans, 15.0), proc.log_path.read_text()
    xy = np.array([(p.pose.position.x, p.pose.position.y) for p in got["plan"][-1].poses])
    assert np.abs(xy[:, 1] - 5.0).max() > 1.0
    # odometry keeps flowing, so the robot is commanded to move until the shutdown's zero command
    assert ros_node.spin_until(lambda: got["cmd"] and got["cmd"][-1].linear.x > 0.05, 10.0)
    proc.send_signal(2)
    assert ros_node.spin_until(lambda: proc.poll() is not None, 15.0)
    ros_node.spin_until(lambda: False, 0.3)
    pub_odom.cancel()
    assert proc.returncode == 0
    moving = max(k for k, c in enumerate(got["cmd"]) if c.linear.x > 0.05)
    assert all(c.linear.x == 0.0 and c.angular.z == 0.0 for c in got["cmd"][moving + 1:])
    assert len(got["cmd"]) > moving + 1


def test_node_samples_waypoints_from_ground_truth(ros_node, spawn):
    from ctramp_sim.terrain import TerrainConfig, generate_terrain
    from ctramp_navigation.traversability import contains, largest_traversable_region
    terrain = generate_terrain(TerrainConfig(size_m=15.0, cells=128), seed=4)
    region = largest_traversable_region(terrain)
    n = ros_node.node
    gt_pub = n.create_publisher(type(heightmap_to_msg(terrain.heights, 0.1, 0.0)),
                                "/world/ground_truth", MAP_QOS)
    gt_pub.publish(heightmap_to_msg(terrain.heights, terrain.resolution_m, 0.0))
    proc = spawn(["python", "-m", "ctramp_navigation.navigator_node", "--ros-args", "-r", f"__ns:={NS}",
                  "-p", "num_waypoints:=3", "-p", "seed:=7", "-p", "waypoint_min_sep_m:=3.0"],
                 name="navigator_gt")
    got = collect(ros_node)
    assert ros_node.spin_until(
        lambda: any(s["num_waypoints"] == 3 for s in got["status"]), 30.0), proc.log_path.read_text()
    s = [s for s in got["status"] if s["num_waypoints"] == 3][-1]
    assert s["goal_index"] == 0
    assert contains(region, np.array([s["goal_xy"]]), terrain.resolution_m).all()


def test_node_rejects_bad_parameters(spawn):
    proc = spawn(["python", "-m", "ctramp_navigation.navigator_node", "--ros-args",
                  "-p", "waypoints:=[1.0, 2.0, 3.0]"], name="bad")
    assert proc.wait(timeout=30) == 2
    assert "waypoints" in proc.log_path.read_text()


def test_map_stamped_in_the_future_before_the_clock_runs_is_forgotten(ros_node, spawn):
    """Before the first /clock a map's stamp cannot be judged; one stamped 1e6 s would otherwise
    win over every true map for good (found by tools/fuzz_topics.py)."""
    from rosgraph_msgs.msg import Clock

    proc = spawn(["python", "-m", "ctramp_navigation.navigator_node", "--ros-args", "-r", f"__ns:={NS}",
                  "-p", "use_sim_time:=true", "-p", "waypoints:=[8.0, 5.0]"], name="navigator_future")
    n = ros_node.node
    got = collect(ros_node)
    map_pub = n.create_publisher(OccupancyGrid, f"{NS}/obstacles", MAP_QOS)
    assert ros_node.wait_for_subscriber(f"{NS}/obstacles", 30.0), proc.log_path.read_text()
    free = np.zeros((100, 100), np.int8)
    map_pub.publish(occupancy_grid_msg(free, 0.1, 1.0e6))   # no /clock yet: taken
    ros_node.spin_until(lambda: False, 1.0)
    clock_pub = n.create_publisher(Clock, "/clock", 10)
    odom_pub = n.create_publisher(Odometry, f"{NS}/odom", ODOM_QOS)
    t0 = [10.0]

    def tick() -> None:
        t0[0] += 0.05
        c = Clock()
        c.clock.sec, c.clock.nanosec = int(t0[0]), int((t0[0] % 1) * 1e9)
        clock_pub.publish(c)
        odom_pub.publish(odom(2.0, 5.0, 0.0))

    timer = n.create_timer(0.05, tick)
    assert ros_node.spin_until(lambda: got["status"], 30.0), proc.log_path.read_text()
    wall = free.copy()
    wall[30:70, 50:53] = 100   # across the straight line to the goal
    map_pub.publish(occupancy_grid_msg(wall, 0.1, t0[0]))

    def around_the_wall(plan: Path) -> bool:
        xy = np.array([(p.pose.position.x, p.pose.position.y) for p in plan.poses]).reshape(-1, 2)
        at_wall = xy[(xy[:, 0] > 4.9) & (xy[:, 0] < 5.4)]
        return len(at_wall) > 0 and bool((np.abs(at_wall[:, 1] - 5.0) > 2.0).all())

    assert ros_node.spin_until(lambda: got["plan"] and around_the_wall(got["plan"][-1]), 30.0), \
        proc.log_path.read_text()
    timer.cancel()
    log = proc.log_path.read_text()
    # taken before the clock ran and forgotten once it did (or, had it come late, refused outright)
    assert "ahead of the clock" in log, log
