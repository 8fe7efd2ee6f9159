"""Cross-process test: the mapping node in /robot1, fed odometry + synthetic clouds from here."""
from __future__ import annotations

import ast

import numpy as np
import pytest

pytestmark = pytest.mark.ros

LIDAR_Z_M = 0.3
GROUND_Z_M = 0.1
BOX = (6.0, 6.5, 4.5, 5.5, 1.1)   # x0, x1, y0, y1, top z (1.0 m above the ground)
RES = 0.1


def world_points() -> np.ndarray:
    """A flat patch at GROUND_Z_M with a box top at BOX[4], sampled every 0.05 m."""
    xs, ys = np.meshgrid(np.arange(3.5, 8.0, 0.05) + 0.025, np.arange(3.0, 7.0, 0.05) + 0.025)
    xy = np.column_stack([xs.ravel(), ys.ravel()])
    in_box = (xy[:, 0] > BOX[0]) & (xy[:, 0] < BOX[1]) & (xy[:, 1] > BOX[2]) & (xy[:, 1] < BOX[3])
    return np.column_stack([xy, np.where(in_box, BOX[4], GROUND_Z_M)])


def odom_msg(stamp_s: float, x_m: float, frame: str = "map"):
    from nav_msgs.msg import Odometry
    from ctramp_common.conversions import s_to_stamp
    msg = Odometry()
    msg.header.frame_id = frame
    msg.header.stamp = s_to_stamp(stamp_s)
    msg.child_frame_id = "robot1/base_link"
    msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = x_m, 5.0, GROUND_Z_M
    msg.pose.pose.orientation.w = 1.0
    return msg


def test_node_maps_clouds_and_survives_bad_input(ros_node, spawn) -> None:
    from ctramp_msgs.msg import HeightMap, Trajectory
    from nav_msgs.msg import OccupancyGrid, Odometry
    from sensor_msgs.msg import PointCloud2
    from std_srvs.srv import Trigger

    from ctramp_common import conversions as rc
    from ctramp_common.qos import MAP_QOS

    proc = spawn(["python", "-m", "ctramp_mapping.mapping_node", "--ros-args", "-r", "__ns:=/robot1",
                  "-p", "robot_id:=robot1", "-p", "size_m:=10.0", "-p", "cells:=100",
                  "-p", f"lidar_offset_xyz:=[0.0, 0.0, {LIDAR_Z_M - GROUND_Z_M}]", "-p", "publish_rate_hz:=5.0",
                  "-p", "trajectory_rate_hz:=5.0", "-p", "min_range_m:=0.0"], name="mapping")
    node = ros_node.node
    got: dict[str, object] = {}
    for topic, typ in (("map", OccupancyGrid), ("elevation_map", HeightMap), ("obstacles", OccupancyGrid),
                       ("trajectory", Trajectory)):
        node.create_subscription(typ, f"/robot1/{topic}", lambda m, t=topic: got.__setitem__(t, m), MAP_QOS)
    pub_odom = node.create_publisher(Odometry, "/robot1/odom", 10)
    pub_cloud = node.create_publisher(PointCloud2, "/robot1/points", 10)
    client = node.create_client(Trigger, "/robot1/publish_map")
    assert ros_node.wait_for_subscriber("/robot1/points", 30.0), proc.log_path.read_text()
    assert ros_node.wait_for_subscriber("/robot1/odom", 15.0)

    world = world_points()
    state = {"k": 0, "moving_since": None}

    def x_at(k: float) -> float:
        """Robot x: parked at 2.0 m until the node has answered, then +0.05 m per step for 20 steps."""
        start = state["moving_since"]
        return 2.0 if start is None else 2.0 + 0.05 * float(np.clip(k - start, 0, 20))

    def feed() -> None:
        """One odometry step (0.1 s) and a cloud stamped between the last two poses."""
        k = state["k"]
        state["k"] += 1
        pub_odom.publish(odom_msg(10.0 + 0.1 * k, x_at(k)))
        if k >= 1:
            stamp, x = 10.0 + 0.1 * k - 0.05, (x_at(k) + x_at(k - 1)) / 2
            sensor = np.array([x, 5.0, LIDAR_Z_M])
            pub_cloud.publish(rc.xyz_to_pointcloud2(world - sensor, frame_id="robot1/lidar", stamp_s=stamp))

    def answered() -> bool:
        feed()
        return "elevation_map" in got

    assert ros_node.spin_until(answered, 30.0), proc.log_path.read_text()
    state["moving_since"] = state["k"]

    def moved() -> bool:
        feed()
        return state["k"] > state["moving_since"] + 25

    assert ros_node.spin_until(moved, 30.0)
    assert ros_node.spin_until(
        lambda: got["trajectory"].x[-1] > 2.9 and rc.heightmap_from_msg(got["elevation_map"]).confidence.sum() == 45 * 40
        if "trajectory" in got else False, 10.0), proc.log_path.read_text()

    hm = rc.heightmap_from_msg(got["elevation_map"])
    assert hm.elevation.shape == (100, 100) and hm.resolution_m == pytest.approx(RES) and hm.frame_id == "map"
    cx = lambda i: (i + 0.5) * RES  # noqa: E731
    j_box, i_box = 50, 62      # (6.25, 5.05): inside the box
    j_gnd, i_gnd = 60, 45      # (4.55, 6.05): ground
    assert hm.elevation[j_box, i_box] == pytest.approx(BOX[4], abs=1e-3)
    assert hm.elevation[j_gnd, i_gnd] == pytest.approx(GROUND_Z_M, abs=1e-3)
    assert np.isnan(hm.elevation[5, 5]) and np.isnan(hm.variance[5, 5]) and hm.variance[j_gnd, i_gnd] > 0
    assert cx(i_box) > BOX[0] and cx(i_gnd) < BOX[0]
    assert ros_node.spin_until(lambda: got["map"].header.stamp == got["elevation_map"].header.stamp
                               and got["obstacles"].header.stamp == got["elevation_map"].header.stamp, 5.0)
    heights = rc.occupancy_grid_to_array(got["map"])
    obstacles = rc.occupancy_grid_to_array(got["obstacles"])
    assert (heights[j_box, i_box], heights[j_gnd, i_gnd], heights[5, 5]) == (100, 10, -1)
    assert (obstacles[j_box, i_box], obstacles[j_gnd, i_gnd], obstacles[5, 5]) == (100, 0, -1)
    assert np.count_nonzero(obstacles == 100) == 5 * 10     # exactly the box's 0.5 m x 1.0 m
    traj = got["trajectory"]
    stamps, xy = rc.trajectory_from_msg(traj)
    assert traj.robot_id == "robot1" and traj.first_index == 0 and traj.header.frame_id == "map"
    assert stamps[0] >= 10.0 and xy[0] == pytest.approx([2.0, 5.0]) and xy[-1] == pytest.approx([3.0, 5.0], abs=0.06)
    assert 9 <= len(xy) <= 11 and np.all(np.diff(xy[:, 0]) >= 0.1 - 1e-6) and np.all(np.diff(stamps) > 0)

    # Bad input: each is dropped and counted, the node keeps running and the map is unchanged.
    before = rc.heightmap_from_msg(got["elevation_map"])
    k = state["k"]
    newest = 10.0 + 0.1 * (k - 1)
    sensor = np.array([x_at(k - 1), 5.0, LIDAR_Z_M])
    nan_cloud = np.full((50, 3), np.nan)
    mixed = np.vstack([world[:10] - sensor, nan_cloud, [[8.0, 0.0, 0.0]]])   # NaN + beyond the map's edge

    def drops() -> dict[str, int]:
        future = client.call_async(Trigger.Request())
        ros_node.spin_until(future.done, 5.0)
        if not future.done():
            return {}
        return ast.literal_eval(future.result().message.split("drops ", 1)[1])

    bad_inputs = [  # (what is sent, the drop counter it must raise)
        (lambda: pub_cloud.publish(rc.xyz_to_pointcloud2(world - sensor, frame_id="robot2/lidar", stamp_s=newest)), "cloud frame"),
        (lambda: pub_cloud.publish(rc.xyz_to_pointcloud2(world - sensor + [0, 0, 0.5], frame_id="robot1/lidar", stamp_s=newest - 0.5)),
         "scan rejected"),                                                           # out of order
        (lambda: pub_cloud.publish(rc.xyz_to_pointcloud2(world - sensor, frame_id="robot1/lidar", stamp_s=newest + 60.0)),
         "no pose"),                                                                 # far past the odometry
        (lambda: pub_odom.publish(odom_msg(newest - 1.0, 0.0)), "odom"),             # out-of-order odometry
        (lambda: pub_odom.publish(odom_msg(newest + 0.01, 9.0, frame="robot1/odom")), "odom frame"),
    ]
    assert client.wait_for_service(timeout_sec=10.0)
    counts = drops()
    for send, key in bad_inputs:
        want = counts.get(key, 0) + 1
        send()
        assert ros_node.spin_until(lambda: drops().get(key, 0) >= want, 10.0), (key, counts)
        counts = drops()
        assert counts[key] == want, (key, counts)

    # What real LiDARs always send is counted on /diagnostics, neither dropped nor warned about:
    # an empty sweep, a sweep of no-returns only, and NaN and beyond-the-map points among good ones.
    from diagnostic_msgs.msg import DiagnosticArray

    name, health = "/robot1/elevation_mapping: mapping", []
    node.create_subscription(DiagnosticArray, "/diagnostics",
                             lambda m: health.extend((m.header.stamp, s) for s in m.status if s.name == name), 10)

    def figure(key: str) -> int:
        return int({kv.key: kv.value for kv in health[-1][1].values}.get(key, 0)) if health else -1

    assert ros_node.spin_until(lambda: figure("points.used") > 0, 10.0), proc.log_path.read_text()
    base = {k: figure(k) for k in ("clouds.empty", "points.no_return", "points.outside_map")}
    for cloud in (np.empty((0, 3)), nan_cloud, mixed):
        pub_cloud.publish(rc.xyz_to_pointcloud2(cloud, frame_id="robot1/lidar", stamp_s=newest))
    assert ros_node.spin_until(lambda: figure("clouds.empty") >= base["clouds.empty"] + 2
                               and figure("points.no_return") >= base["points.no_return"] + 100
                               and figure("points.outside_map") >= base["points.outside_map"] + 1, 10.0), \
        (base, {kv.key: kv.value for kv in health[-1][1].values} if health else None)
    assert drops() == counts
    status = health[-1][1]
    assert status.hardware_id == "robot1" and status.level in (b"\x01", b"\x02"), status
    assert "odom" in status.message and "points" not in status.message, status.message   # odometry stopped
    keys = {kv.key for kv in status.values}
    assert {"points.rate_hz", "points.age_s", "odom.rate_hz", "odom.age_s", "dropped.cloud_frame", "dropped.odom",
            "points.out_of_range", "clouds.empty", "map.scans_fused", "checkpoint"} <= keys, keys
    assert ros_node.spin_until(lambda: len(health) >= 5, 10.0)
    periods = np.diff([rc.stamp_to_s(stamp) for stamp, _ in health[-5:]])
    assert 0.5 < float(np.median(periods)) < 1.5, periods       # 1 Hz
    assert proc.poll() is None, proc.log_path.read_text()
    after_msg = {}
    node.create_subscription(HeightMap, "/robot1/elevation_map", lambda m: after_msg.__setitem__("m", m), MAP_QOS)
    assert ros_node.spin_until(lambda: "m" in after_msg, 10.0)
    after = rc.heightmap_from_msg(after_msg["m"])
    np.testing.assert_array_equal(after.confidence, before.confidence)
    # The mixed cloud's 10 good points re-measure ground cells at the same height; nothing else moved.
    np.testing.assert_allclose(after.elevation, before.elevation, atol=1e-4)
    log = proc.log_path.read_text()
    assert "dropped (cloud frame" in log and "dropped (no pose" in log and "Traceback" not in log
    assert "bad points" not in log and "empty cloud" not in log and "no usable points" not in log


def test_bad_parameter_exits_non_zero_naming_it(spawn) -> None:
    proc = spawn(["python", "-m", "ctramp_mapping.mapping_node", "--ros-args", "-p", "cells:=0"], name="bad_param")
    assert proc.wait(timeout=60) == 2
    assert "parameter cells is invalid" in proc.log_path.read_text()


def test_pose_stamped_in_the_future_before_the_clock_runs_is_forgotten(ros_node, spawn) -> None:
    """Before the first /clock an odometry stamp cannot be judged; a pose stamped 1e6 s would make
    every true pose after it "out of order". Once the clock runs it is forgotten."""
    from ctramp_msgs.msg import Trajectory
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock

    from ctramp_common import conversions as rc
    from ctramp_common.qos import MAP_QOS

    proc = spawn(["python", "-m", "ctramp_mapping.mapping_node", "--ros-args", "-r", "__ns:=/robot1",
                  "-p", "use_sim_time:=true", "-p", "robot_id:=robot1", "-p", "size_m:=10.0", "-p", "cells:=100",
                  "-p", "trajectory_rate_hz:=5.0"], name="mapping_future")
    node = ros_node.node
    got: list[Trajectory] = []
    node.create_subscription(Trajectory, "/robot1/trajectory", got.append, MAP_QOS)
    pub_odom = node.create_publisher(Odometry, "/robot1/odom", 10)
    assert ros_node.wait_for_subscriber("/robot1/odom", 30.0), proc.log_path.read_text()
    for _ in range(5):   # best effort: sent a few times (the repeats are refused as not newer)
        pub_odom.publish(odom_msg(1.0e6, 2.0))   # no /clock yet: taken
        ros_node.spin_until(lambda: False, 0.2)
    pub_clock = node.create_publisher(Clock, "/clock", 10)
    state = {"t": 10.0}

    def tick() -> None:
        state["t"] += 0.05
        t = state["t"]
        c = Clock()
        c.clock = rc.s_to_stamp(t)
        pub_clock.publish(c)
        pub_odom.publish(odom_msg(t, 2.0 + 0.2 * (t - 10.0)))   # 0.2 m/s along x

    timer = node.create_timer(0.05, tick)

    def moved() -> bool:
        if not got:
            return False
        stamps, xy = rc.trajectory_from_msg(got[-1])
        return len(stamps) > 3 and xy[-1, 0] > 3.0 and stamps.max() < 1.0e5

    assert ros_node.spin_until(moved, 30.0), proc.log_path.read_text()
    timer.cancel()
    log = proc.log_path.read_text()
    assert "taken before the clock ran" in log and "forgotten" in log, log
