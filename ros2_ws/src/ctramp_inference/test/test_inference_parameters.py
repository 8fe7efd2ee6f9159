"""The inference node's parameters through its SetParameters service, as ``ros2 param set`` does:
read-only ones are refused, bad values are refused by name and range (the old value stays), a new
working_min_confidence changes working_obstacles at once, and a method whose weights are missing
is refused while one whose weights are there is loaded."""
import shutil

import numpy as np
import pytest

pytestmark = pytest.mark.ros
CELLS = 64
RES = 30.0 / CELLS
NODE = "/robot1/inference"


def test_parameter_table_lists_every_method():
    from ctramp_inference.inference_params import METHODS
    from ctramp_inference.models.ensemble import METHODS as BUILT

    assert sorted(METHODS) == sorted(BUILT)


def _expected_known(observed: np.ndarray, height_msg, min_confidence: float) -> np.ndarray:
    """Known cells of working_obstacles per ctramp_inference.fusion.working_obstacles."""
    from ctramp_common.conversions import heightmap_from_msg

    pred = heightmap_from_msg(height_msg)
    predicted = np.isnan(observed) & ~np.isnan(pred.elevation)
    return ~np.isnan(observed) | (predicted & (pred.confidence >= min_confidence))


def test_live_parameters_are_checked_and_applied(spawn, ros_node, tiny_models, tmp_path, peer_update):
    from ctramp_common.conversions import heightmap_to_msg, occupancy_grid_to_array
    from ctramp_common.parameter_client import get_parameters, set_parameters
    from ctramp_common.qos import MAP_QOS, PEER_QOS
    from ctramp_msgs.msg import HeightMap, PeerTrajectoryUpdate
    from nav_msgs.msg import OccupancyGrid

    models = tmp_path / "models"
    shutil.copytree(tiny_models, models)
    shutil.rmtree(models / "vae")   # a method whose weights are missing
    proc = spawn(["python", "-m", "ctramp_inference.inference_node", "--ros-args", "-r", "__ns:=/robot1",
                  "-p", f"model_dir:={models}", "-p", "region_threshold:=0.0", "-p", "min_period_s:=0.0",
                  "-p", "working_min_confidence:=1.0"], name="inference_params")
    node = ros_node.node
    heights, working = [], []
    node.create_subscription(HeightMap, "/robot1/predicted_heightmap", heights.append, MAP_QOS)
    node.create_subscription(OccupancyGrid, "/robot1/working_obstacles", working.append, MAP_QOS)
    map_pub = node.create_publisher(HeightMap, "/robot1/elevation_map", MAP_QOS)
    peer_pub = node.create_publisher(PeerTrajectoryUpdate, "/robot1/peer_trajectories", PEER_QOS)
    assert ros_node.spin_until(lambda: peer_pub.get_subscription_count() > 0
                               and map_pub.get_subscription_count() > 0, 60.0), proc.log_path.read_text()

    def set_one(name, value):
        (result,) = set_parameters(node, NODE, {name: value}, ros_node.spin_until, timeout_s=30.0)
        return result

    for name, value in (("robot_id", "robot7"), ("model_dir", "/elsewhere")):
        result = set_one(name, value)
        assert not result.successful and "read-only" in result.reason and name in result.reason, result.reason
    for name, value, words in (("method", "nonsense", "one of: fill_residual, vae_cl, vae, vae_traj_raster"),
                               ("min_period_s", -5.0, ">= 0"), ("region_threshold", 2.0, "-1 or in [0, 1]"),
                               ("working_min_confidence", "high", "must be a double"),
                               ("min_peer_points", 0, ">= 1")):
        result = set_one(name, value)
        assert not result.successful and f"parameter '{name}'" in result.reason and words in result.reason, \
            result.reason
    result = set_one("method", "vae")   # a valid choice whose weights are not in model_dir
    assert not result.successful and "vae" in result.reason, result.reason
    assert get_parameters(node, NODE, ["method", "min_period_s", "region_threshold"], ros_node.spin_until) == \
        {"method": "fill_residual", "min_period_s": 0.0, "region_threshold": 0.0}

    observed = np.full((CELLS, CELLS), np.nan, np.float32)
    observed[:, : CELLS // 3] = np.linspace(0.0, 0.3, CELLS, dtype=np.float32)[:, None]
    map_pub.publish(heightmap_to_msg(observed, RES, 1.0))
    peer_pub.publish(peer_update())
    assert ros_node.spin_until(lambda: heights and working, 30.0), proc.log_path.read_text()
    strict = _expected_known(observed, heights[-1], 1.0)
    np.testing.assert_array_equal(occupancy_grid_to_array(working[-1]) >= 0, strict)
    everything = _expected_known(observed, heights[-1], 0.0)
    assert everything.sum() > strict.sum(), "no predicted cell below confidence 1: nothing to show"

    n = len(working)
    assert set_one("working_min_confidence", 0.0).successful   # predicted again at once, with the new threshold
    assert ros_node.spin_until(lambda: len(working) > n and len(heights) > n, 30.0), proc.log_path.read_text()
    np.testing.assert_array_equal(occupancy_grid_to_array(working[-1]) >= 0,
                                  _expected_known(observed, heights[-1], 0.0))

    n = len(heights)
    assert set_one("method", "vae_cl").successful   # its weights load; the next prediction uses it
    assert ros_node.spin_until(lambda: len(heights) > n, 30.0), proc.log_path.read_text()
    assert get_parameters(node, NODE, ["method"], ros_node.spin_until) == {"method": "vae_cl"}
    assert "parameters set: {'method': 'vae_cl'}" in proc.log_path.read_text() and proc.poll() is None
