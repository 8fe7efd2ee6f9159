"""Inference node across processes: predicts from a peer trajectory, keeps observed cells,
fails fast with exit code 2 on missing or corrupt weights."""
import array

import numpy as np
import pytest

pytestmark = pytest.mark.ros
CELLS = 64
RES = 30.0 / CELLS


@pytest.fixture(scope="module")
def model_dir(tiny_models):
    return tiny_models


def _observed_map() -> np.ndarray:
    h = np.full((CELLS, CELLS), np.nan, np.float32)
    h[:, : CELLS // 3] = np.linspace(0.0, 0.3, CELLS, dtype=np.float32)[:, None]
    return h


def _node_cmd(model_dir, **params):
    args = ["python", "-m", "ctramp_inference.inference_node", "--ros-args", "-r", "__ns:=/robot1",
            "-p", "robot_id:=robot1", "-p", f"model_dir:={model_dir}"]
    for k, v in params.items():
        args += ["-p", f"{k}:={v}"]
    return args


def test_predicts_beyond_own_observations(spawn, ros_node, model_dir, peer_update, input_publishers):
    from ctramp_common.conversions import heightmap_from_msg, heightmap_to_msg
    from ctramp_common.qos import MAP_QOS
    from ctramp_msgs.msg import HeightMap
    from nav_msgs.msg import OccupancyGrid

    proc = spawn(_node_cmd(model_dir, region_threshold=0.0, min_period_s=0.0), name="inference")
    got: dict[str, object] = {}
    node = ros_node.node
    node.create_subscription(HeightMap, "/robot1/predicted_heightmap",
                             lambda m: got.__setitem__("height", m), MAP_QOS)
    node.create_subscription(OccupancyGrid, "/robot1/predicted_map", lambda m: got.__setitem__("map", m), MAP_QOS)
    node.create_subscription(OccupancyGrid, "/robot1/working_obstacles",
                             lambda m: got.__setitem__("working", m), MAP_QOS)
    map_pub, peer_pub = input_publishers(node)
    observed = _observed_map()
    map_pub.publish(heightmap_to_msg(observed, RES, 1.0))
    assert ros_node.spin_until(lambda: peer_pub.get_subscription_count() > 0, 60.0), proc.log_path.read_text()

    peer_pub.publish(peer_update(40))
    assert ros_node.spin_until(lambda: len(got) == 3, 30.0), (sorted(got), proc.log_path.read_text())

    pred = heightmap_from_msg(got["height"])
    known = ~np.isnan(observed)
    np.testing.assert_array_equal(pred.elevation[known], observed[known])   # observed cells win
    predicted = ~known & ~np.isnan(pred.elevation)
    assert predicted.sum() > 0, "no cell beyond the robot's own observations was predicted"
    assert np.all(pred.confidence[known] == 1.0)
    grid = np.frombuffer(got["map"].data, np.int8).reshape(CELLS, CELLS)
    assert np.all(grid[predicted] >= 0) and np.all(grid[~known & ~predicted] == -1)
    assert proc.poll() is None


def test_a_held_back_peer_update_republishes_nothing_and_a_new_map_does(spawn, ros_node, model_dir, peer_update,
                                                                      input_publishers):
    """While a peer's prediction is held back (peer_refresh_period_s), its relay deliveries leave
    the fused map as it was, so nothing is published again; the robot's own new map is."""
    from ctramp_common.conversions import heightmap_from_msg, heightmap_to_msg
    from ctramp_common.qos import MAP_QOS
    from ctramp_msgs.msg import HeightMap

    proc = spawn(_node_cmd(model_dir, region_threshold=0.0, min_period_s=0.0, peer_refresh_period_s=1000.0),
                 name="inference")
    got: list = []
    node = ros_node.node
    node.create_subscription(HeightMap, "/robot1/predicted_heightmap", got.append, MAP_QOS)
    map_pub, peer_pub = input_publishers(node)
    observed = _observed_map()
    map_pub.publish(heightmap_to_msg(observed, RES, 1.0))
    assert ros_node.spin_until(lambda: peer_pub.get_subscription_count() > 0, 60.0), proc.log_path.read_text()
    peer_pub.publish(peer_update(40))
    assert ros_node.spin_until(lambda: len(got) == 1, 30.0), proc.log_path.read_text()

    peer_pub.publish(peer_update(44))          # grown, but held back for 1000 s
    ros_node.spin_until(lambda: len(got) > 1, 2.0)
    assert len(got) == 1, "a held-back peer update republished the same fused map"

    observed[:, CELLS // 3] = 0.1                # the robot's own map grew
    map_pub.publish(heightmap_to_msg(observed, RES, 2.0))
    assert ros_node.spin_until(lambda: len(got) == 2, 30.0), proc.log_path.read_text()
    known = ~np.isnan(observed)
    np.testing.assert_array_equal(heightmap_from_msg(got[-1]).elevation[known], observed[known])
    assert proc.poll() is None


def test_missing_model_exits_2_naming_file(spawn, tmp_path):
    proc = spawn(_node_cmd(tmp_path / "no_models"), name="inference_missing")
    assert proc.wait(timeout=60) == 2
    log = proc.log_path.read_text()
    assert "no_models" in log and "error" in log.lower()


def test_corrupt_weights_exit_2(spawn, model_dir, tmp_path):
    import shutil

    bad = tmp_path / "models"
    shutil.copytree(model_dir, bad)
    from ctramp_inference.predictor import required_model_files

    target = bad / required_model_files()[-1]   # a weights file of the node's default method
    target.write_bytes(target.read_bytes()[:100])
    proc = spawn(_node_cmd(bad), name="inference_corrupt")
    assert proc.wait(timeout=60) == 2
    assert target.name in proc.log_path.read_text()


def test_any_map_geometry_and_bad_input_rejected_by_name(spawn, ros_node, model_dir):
    """A 50 m map with origin (-40, 20) at 0.25 m: predictions land along the peer's path. A map
    whose size disagrees with its data, and a trajectory in another frame, are warned about by
    name and counted; the node keeps running."""
    from ctramp_common.conversions import heightmap_from_msg, heightmap_to_msg
    from ctramp_common.qos import MAP_QOS, PEER_QOS
    from ctramp_msgs.msg import HeightMap, PeerTrajectoryUpdate

    proc = spawn(_node_cmd(model_dir, region_threshold=0.0, min_period_s=0.0), name="inference_geometry")
    got: list = []
    node = ros_node.node
    node.create_subscription(HeightMap, "/robot1/predicted_heightmap", got.append, MAP_QOS)
    map_pub = node.create_publisher(HeightMap, "/robot1/elevation_map", MAP_QOS)
    peer_pub = node.create_publisher(PeerTrajectoryUpdate, "/robot1/peer_trajectories", PEER_QOS)
    assert ros_node.spin_until(lambda: peer_pub.get_subscription_count() > 0
                               and map_pub.get_subscription_count() > 0, 60.0), proc.log_path.read_text()

    bad = heightmap_to_msg(np.zeros((10, 10), np.float32), 0.25, 1.0)
    bad.width = 11                                      # size disagrees with the data length
    map_pub.publish(bad)
    assert ros_node.spin_until(lambda: "rejected elevation_map" in proc.log_path.read_text(), 30.0), \
        proc.log_path.read_text()
    cells, res, origin = 200, 0.25, (-40.0, 20.0)
    observed = np.full((cells, cells), np.nan, np.float32)
    observed[:, :40] = 0.1                              # the observer saw the west 10 m
    map_pub.publish(heightmap_to_msg(observed, res, 2.0, origin_xy_m=origin))

    def update(frame: str, seq: int) -> PeerTrajectoryUpdate:
        upd = PeerTrajectoryUpdate()
        upd.source_robot_id, upd.destination_robot_id = "robot2", "robot1"
        upd.sequence, upd.total_points, upd.full = seq, 60, True
        upd.segment.header.frame_id = frame
        upd.segment.robot_id = "robot2"
        upd.segment.x = array.array("f", np.linspace(-30.0, 5.0, 60, dtype=np.float32))   # map frame
        upd.segment.y = array.array("f", np.full(60, 50.0, np.float32))
        upd.segment.stamps = array.array("d", np.linspace(0, 30, 60))
        return upd

    peer_pub.publish(update("odom", 0))                 # wrong frame: rejected by name
    assert ros_node.spin_until(lambda: "frame 'odom'" in proc.log_path.read_text(), 30.0), \
        proc.log_path.read_text()
    assert not got
    peer_pub.publish(update("map", 0))
    assert ros_node.spin_until(lambda: len(got) > 0, 30.0), proc.log_path.read_text()
    pred = heightmap_from_msg(got[-1])
    assert (pred.elevation.shape, pred.resolution_m, pred.origin_xy_m) == ((cells, cells), res, origin)
    predicted = np.isnan(observed) & ~np.isnan(pred.elevation)
    assert predicted.sum() > 0
    rows, _ = np.nonzero(predicted)
    path_row = (50.0 - origin[1]) / res                 # the peer drove along y = 50 m
    assert np.mean(np.abs(rows + 0.5 - path_row) * res <= 12.0) >= 0.8
    log = proc.log_path.read_text()
    assert "rejected elevation_map" in log and "11x10" in log and "maps rejected so far" in log
    assert proc.poll() is None
