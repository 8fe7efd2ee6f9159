"""A robot drives 150 m down a straight line (five times the 30 m map) with a rolling map.

Replay: odometry and LiDAR clouds of flat ground with a box every 15 m, the robot at 0.5 m per
scan along y = 15 m; a peer's trajectory runs alongside, 8 m north, in the shared map frame.
Checked in the core (ElevationMap, windowed prediction) and through the mapping and inference
nodes: the map keeps filling around the robot, its origin follows it ~150 m, what overlaps is
kept, and predictions land along the peer's path at every origin.
"""
from __future__ import annotations

import array
import time

import numpy as np
import pytest

from ctramp_inference.baselines import CorridorConfig, CorridorPredictor
from ctramp_inference.windowing import GridGeometry, predict_windowed
from ctramp_mapping.elevation_map import ElevationMap, ElevationMapConfig
from ctramp_mapping.layers import obstacle_grid

LINE_Y, PEER_Y = 15.0, 23.0
START_X, DRIVE_M, STEP_M = 15.0, 150.0, 0.5
SENSOR_Z, RANGE_M, SPACING_M = 0.4, 6.0, 0.1
LIDAR_MOUNT_Z = 0.2          # [m] LiDAR above base_link, axes parallel
BOXES = [(x, LINE_Y + 3.0) for x in np.arange(20.0, START_X + DRIVE_M + 10.0, 15.0)]   # 1 m x 1 m centres
BOX_TOP_M = 0.8
CORRIDOR_M = 2.0


def robot_xs() -> np.ndarray:
    return START_X + np.arange(0.0, DRIVE_M + STEP_M / 2, STEP_M)


def peer_xy() -> np.ndarray:
    xs = np.arange(START_X - 5.0, START_X + DRIVE_M + 10.0, 0.5)
    return np.column_stack([xs, np.full(xs.size, PEER_Y)])


def in_box(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    hit = np.zeros(np.broadcast_shapes(np.shape(x), np.shape(y)), bool)
    for bx, by in BOXES:
        hit |= (np.abs(x - bx) < 0.5) & (np.abs(y - by) < 0.5)
    return hit


def scan(x: float) -> np.ndarray:
    """World points a LiDAR at (x, LINE_Y) sees within RANGE_M: ground at z 0, box tops."""
    g = np.arange(-RANGE_M, RANGE_M, SPACING_M) + SPACING_M / 2
    px, py = np.meshgrid(x + g, LINE_Y + g)
    px, py = px.ravel(), py.ravel()
    keep = np.hypot(px - x, py - LINE_Y) <= RANGE_M
    px, py = px[keep], py[keep]
    return np.column_stack([px, py, np.where(in_box(px, py), BOX_TOP_M, 0.0)])


def near_path(geom: GridGeometry, xy: np.ndarray, radius_m: float) -> np.ndarray:
    """[j, i] cells whose centre is within radius_m of the path (a segment along x here)."""
    cx = geom.origin_xy_m[0] + (np.arange(geom.cols) + 0.5) * geom.resolution_m
    cy = geom.origin_xy_m[1] + (np.arange(geom.rows) + 0.5) * geom.resolution_m
    dx = np.maximum(0.0, np.maximum(xy[0, 0] - cx, cx - xy[-1, 0]))
    return np.hypot(dx[None, :], (cy - xy[0, 1])[:, None]) <= radius_m


class Corridor:
    """The non-learned corridor baseline behind the predictor's interface: it fills the cells
    within CORRIDOR_M of the peer's path, so where predictions land is known exactly."""

    def __init__(self) -> None:
        self.impl = CorridorPredictor(CorridorConfig(radius_m=CORRIDOR_M))
        self.cfg = self.impl.cfg

    def predict(self, height, peer_traj_xy=None, region_threshold=None):
        return self.impl.predict(height, np.zeros((0, 2)) if peer_traj_xy is None else peer_traj_xy)


def assert_lands_along_peer_path(height: np.ndarray, observed: np.ndarray, geom: GridGeometry) -> None:
    predicted = ~np.isnan(height) & np.isnan(observed)
    corridor = near_path(geom, peer_xy(), CORRIDOR_M + geom.resolution_m)
    assert predicted.sum() > 1000, "nothing predicted"
    assert not (predicted & ~corridor).any(), "a prediction landed away from the peer's path"
    on_path = near_path(geom, peer_xy(), 1.0) & np.isnan(observed)
    assert on_path.sum() > 1000 and predicted[on_path].mean() > 0.95


def check_map_around_robot(emap: ElevationMap, robot_x: float) -> None:
    """Known near the robot, kept behind it, ground flat, the boxes in the square found."""
    geom = GridGeometry(emap.origin_xy_m, emap.resolution_m, *emap.shape)
    cx = geom.origin_xy_m[0] + (np.arange(geom.cols) + 0.5) * geom.resolution_m
    cy = geom.origin_xy_m[1] + (np.arange(geom.rows) + 0.5) * geom.resolution_m
    d = np.hypot(cx[None, :] - robot_x, cy[:, None] - LINE_Y)
    assert emap.known[d <= 5.0].mean() > 0.99, "the map stopped filling around the robot"
    behind = (cx[None, :] < robot_x - RANGE_M - 1.0) & (np.abs(cy[:, None] - LINE_Y) < 2.0)
    assert behind.any() and emap.known[behind].mean() > 0.99, "what overlaps was not kept"
    ground = emap.known & ~in_box(cx[None, :], cy[:, None])
    assert np.abs(emap.elevation[ground]).max() < 0.03
    obstacles = obstacle_grid(emap.elevation, emap.resolution_m) == 100
    boxes_here = [(bx, by) for bx, by in BOXES if cx[0] + 1 < bx < robot_x]
    assert boxes_here
    for bx, by in boxes_here:
        i, j = emap.cell_of(np.array([bx]), np.array([by]))
        assert obstacles[j[0], i[0]], f"box at ({bx}, {by}) not in the obstacle layer"
    assert not (obstacles & ~in_box(cx[None, :], cy[:, None])).any()


def test_core_rolling_map_follows_a_robot_150_m_and_predictions_follow_the_peer() -> None:
    rolling = ElevationMap(ElevationMapConfig(rolling=True))
    fixed = ElevationMap(ElevationMapConfig())
    corridor = Corridor()
    for k, x in enumerate(robot_xs()):
        t = np.array([x, LINE_Y, SENSOR_Z])
        pts = scan(x) - t
        rolling.fuse(pts, np.eye(3), t, 0.1 * k)
        fixed.fuse(pts, np.eye(3), t, 0.1 * k)
        if k % 100 == 50 or k == len(robot_xs()) - 1:    # at x = 40, 90, 140 and 165 m
            geom = GridGeometry(rolling.origin_xy_m, rolling.resolution_m, *rolling.shape)
            pred = predict_windowed(corridor, rolling.elevation, geom, peer_xy())
            assert_lands_along_peer_path(pred.height, rolling.elevation, geom)
    end_x = robot_xs()[-1]
    ox, oy = rolling.origin_xy_m
    assert abs(ox + 15.0 - end_x) <= rolling.config.rolling_threshold_m and oy == 0.0
    assert ox == pytest.approx(150.0, abs=rolling.config.rolling_threshold_m)
    assert rolling.shifts >= DRIVE_M / (2 * rolling.config.rolling_threshold_m)
    check_map_around_robot(rolling, end_x)
    # the fixed square stopped filling once the LiDAR left it (x > 36 m), as before
    assert np.nanmax(fixed.last_update_s) <= 0.1 * (36.0 - START_X) / STEP_M + 1e-9
    assert fixed.origin_xy_m == (0.0, 0.0)


@pytest.mark.ros
def test_mapping_and_inference_nodes_follow_the_robot_150_m(tiny_models) -> None:
    """The replay through MappingNode (rolling:=true) and InferenceNode in one process: sensor
    input by the nodes' subscription callbacks, in order (a 300 kB cloud on a best-effort topic
    may be dropped under load; this test is about the map), maps and predictions over DDS."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from ctramp_common import conversions as rc
    from ctramp_common.qos import MAP_QOS, PEER_QOS
    from ctramp_inference.inference_node import InferenceNode
    from ctramp_mapping.mapping_node import MappingNode
    from ctramp_msgs.msg import HeightMap, PeerTrajectoryUpdate
    from nav_msgs.msg import Odometry

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes = []
    try:
        mapping = MappingNode(context=ctx, namespace="robot1", parameter_overrides=[
            Parameter("robot_id", value="robot1"), Parameter("rolling", value=True),
            Parameter("lidar_extrinsic", value=[0.0, 0.0, LIDAR_MOUNT_Z, 0.0, 0.0, 0.0]),
            Parameter("publish_rate_hz", value=0.0)])
        nodes.append(mapping)
        inference = InferenceNode(context=ctx, namespace="robot1", parameter_overrides=[
            Parameter("robot_id", value="robot1"), Parameter("model_dir", value=str(tiny_models)),
            Parameter("region_threshold", value=0.0),
            Parameter("min_period_s", value=0.0), Parameter("peer_refresh_period_s", value=0.0)])
        nodes.append(inference)
        probe = rclpy.create_node("rolling_probe", context=ctx)
        nodes.append(probe)
        executor = SingleThreadedExecutor(context=ctx)
        for n in nodes:
            executor.add_node(n)
        got: list = []
        probe.create_subscription(HeightMap, "/robot1/predicted_heightmap", got.append, MAP_QOS)
        peer_pub = probe.create_publisher(PeerTrajectoryUpdate, "/robot1/peer_trajectories", PEER_QOS)

        def spin_until(pred, timeout_s: float = 30.0) -> bool:
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline:
                if pred():
                    return True
                executor.spin_once(timeout_sec=0.05)
            return pred()

        xy = peer_xy()
        upd = PeerTrajectoryUpdate()
        upd.header.frame_id = upd.segment.header.frame_id = "map"
        upd.source_robot_id, upd.destination_robot_id = "robot2", "robot1"
        upd.sequence, upd.total_points, upd.full = 0, len(xy), True
        upd.segment.robot_id = "robot2"
        upd.segment.x = array.array("f", xy[:, 0].astype(np.float32))
        upd.segment.y = array.array("f", xy[:, 1].astype(np.float32))
        upd.segment.stamps = array.array("d", np.arange(len(xy), dtype=np.float64))
        assert spin_until(lambda: peer_pub.get_subscription_count() > 0)
        peer_pub.publish(upd)
        assert spin_until(lambda: inference.receiver.known_count("robot2") == len(xy))

        predictors = {"model": inference.predictor, "corridor": Corridor()}
        for k, x in enumerate(robot_xs()):
            stamp = 100.0 + 0.1 * k
            odom = Odometry()
            odom.header.frame_id, odom.header.stamp = "map", rc.s_to_stamp(stamp)
            odom.child_frame_id = "robot1/base_link"
            odom.pose.pose.position.x, odom.pose.pose.position.y = float(x), LINE_Y
            odom.pose.pose.position.z = SENSOR_Z - LIDAR_MOUNT_Z
            odom.pose.pose.orientation.w = 1.0
            mapping._on_odom(odom)
            sensor = np.array([x, LINE_Y, SENSOR_Z])
            mapping._on_cloud(rc.xyz_to_pointcloud2(scan(x) - sensor, frame_id="robot1/lidar", stamp_s=stamp))
            if k % 150 != 75 and k != len(robot_xs()) - 1:   # predict at x = 52.5, 127.5 and 165 m
                continue
            assert mapping.emap.scans_fused == k + 1, dict(mapping.drops)
            origin = mapping.emap.origin_xy_m
            for name, predictor in predictors.items():
                inference.predictor = predictor
                got.clear()
                made = inference.predictions_made
                mapping.publish_map()
                assert spin_until(lambda: inference.predictions_made > made and got
                                  and tuple(rc.heightmap_from_msg(got[-1]).origin_xy_m) == origin), \
                    (name, origin, inference.geom)
                pred = rc.heightmap_from_msg(got[-1])
                observed = mapping.emap.elevation
                keep = ~np.isnan(observed)
                np.testing.assert_array_equal(pred.elevation[keep], observed[keep])   # observed cells win
                if name == "corridor":
                    geom = GridGeometry(pred.origin_xy_m, pred.resolution_m, *pred.elevation.shape)
                    assert_lands_along_peer_path(pred.elevation, observed, geom)
                else:
                    assert (~keep & ~np.isnan(pred.elevation)).any()
        assert mapping.emap.origin_xy_m[0] == pytest.approx(150.0, abs=mapping.emap.config.rolling_threshold_m)
        check_map_around_robot(mapping.emap, robot_xs()[-1])
        assert "odom" not in mapping.drops and "no pose" not in mapping.drops, dict(mapping.drops)
    finally:
        if nodes and "executor" in locals():
            executor.shutdown()
        for n in nodes:
            n.destroy_node()
        ctx.try_shutdown()
