"""The navigator's parameters through its SetParameters service, as ``ros2 param set`` does: read-only
ones are refused, bad values (out of range, wrong type, inflation inside the robot) are refused by
name and the old value stays; a new speed limit changes cmd_vel and a new unknown_cost replans."""
import numpy as np
import pytest

pytestmark = pytest.mark.ros
NS = "/robot1"
NODE = f"{NS}/navigator"


def test_costs_and_speeds_are_live_and_bad_values_are_refused(ros_node, spawn):
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import OccupancyGrid, Odometry, Path

    from ctramp_common.conversions import occupancy_grid_msg
    from ctramp_common.parameter_client import get_parameters, set_parameters
    from ctramp_common.qos import MAP_QOS, ODOM_QOS

    # the robot's pose stays put, so the navigator keeps commanding cruise speed towards the goal
    proc = spawn(["python", "-m", "ctramp_navigation.navigator_node", "--ros-args", "-r", f"__ns:={NS}",
                  "-p", "waypoints:=[25.0, 5.0]", "-p", "stuck_timeout_s:=600.0",
                  "-p", "replan_period_s:=600.0"], name="navigator_params")   # no periodic replan in the test
    n = ros_node.node
    cmds, plans = [], []
    n.create_subscription(Twist, f"{NS}/cmd_vel", cmds.append, 10)
    n.create_subscription(Path, f"{NS}/plan", plans.append, MAP_QOS)
    odom_pub = n.create_publisher(Odometry, f"{NS}/odom", ODOM_QOS)
    map_pub = n.create_publisher(OccupancyGrid, f"{NS}/obstacles", MAP_QOS)
    assert ros_node.wait_for_subscriber(f"{NS}/obstacles", 30.0), proc.log_path.read_text()
    map_pub.publish(occupancy_grid_msg(np.zeros((100, 300), np.int8), 0.1, 0.0))   # 30 m x 10 m, free

    def publish_odom() -> None:
        m = Odometry()
        m.header.frame_id = "map"
        m.pose.pose.position.x, m.pose.pose.position.y = 2.0, 5.0
        m.pose.pose.orientation.w = 1.0
        odom_pub.publish(m)

    n.create_timer(0.05, publish_odom)
    assert ros_node.spin_until(lambda: cmds and cmds[-1].linear.x > 0.9, 30.0), proc.log_path.read_text()

    def set_one(name, value):
        (result,) = set_parameters(n, NODE, {name: value}, ros_node.spin_until)
        return result

    for name, value in (("task", "explore"), ("waypoints", [1.0, 1.0]), ("odom_topic", "odom2")):
        result = set_one(name, value)
        assert not result.successful and "read-only" in result.reason and name in result.reason, result.reason
    for name, value, words in (("unknown_cost", 50.0, "<= 10"), ("max_speed_mps", -1.0, "> 0"),
                               ("max_speed_mps", "fast", "must be a double"), ("max_plan_failures", 0, ">= 1"),
                               ("inflation_radius_m", 0.1, "robot_radius_m")):
        result = set_one(name, value)
        assert not result.successful and name in result.reason and words in result.reason, result.reason
    assert get_parameters(n, NODE, ["unknown_cost", "max_speed_mps", "inflation_radius_m"], ros_node.spin_until) \
        == {"unknown_cost": -1.0, "max_speed_mps": 2.0, "inflation_radius_m": 1.0}

    assert set_one("max_speed_mps", 0.3).successful
    k = len(cmds)
    assert ros_node.spin_until(lambda: len(cmds) >= k + 10, 30.0), proc.log_path.read_text()
    late = [c.linear.x for c in cmds[-5:]]   # published well after the set
    assert all(0.0 < v <= 0.3 + 1e-9 for v in late), late
    assert get_parameters(n, NODE, ["max_speed_mps"], ros_node.spin_until) == {"max_speed_mps": 0.3}

    n_plans = len(plans)
    assert set_one("unknown_cost", 5.0).successful   # new costs: planned again at once
    assert ros_node.spin_until(lambda: len(plans) > n_plans, 15.0), proc.log_path.read_text()
    assert "parameters set: {'unknown_cost': 5.0}" in proc.log_path.read_text() and proc.poll() is None
