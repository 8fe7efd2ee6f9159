"""Real-robot swap (issue 8): with no sim running, a recorded bag's odom and points are replayed
into the mapping, relay and inference nodes, which build maps and predict from them."""
import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture(scope="module")
def recorded_bag(tmp_path_factory):
    from ctramp_datasets.episode import EpisodeConfig, run_episode

    out = tmp_path_factory.mktemp("replay") / "env_000005"
    cfg = EpisodeConfig(n_robots=2, sim_seconds=24.0, lidar_rate_hz=5.0, with_points=True)
    run_episode(5, out, cfg)
    return out


def test_replayed_bag_drives_mapping_and_inference(spawn, ros_node, recorded_bag, tiny_models):
    from ctramp_common.conversions import heightmap_from_msg
    from ctramp_common.qos import MAP_QOS
    from ctramp_msgs.msg import HeightMap

    for rid in ("robot1", "robot2"):
        spawn(["python", "-m", "ctramp_mapping.mapping_node", "--ros-args", "-r", f"__ns:=/{rid}",
               "-p", f"robot_id:={rid}", "-p", "use_sim_time:=true"], name=f"mapping_{rid}")
    spawn(["python", "-m", "ctramp_relay.relay_node", "--ros-args", "-p", "use_sim_time:=true",
           "-p", "robot_ids:=[robot1,robot2]", "-p", "comm_range_m:=60.0"], name="relay")
    inference = spawn(["python", "-m", "ctramp_inference.inference_node", "--ros-args", "-r", "__ns:=/robot1",
                       "-p", "robot_id:=robot1", "-p", f"model_dir:={tiny_models}", "-p", "use_sim_time:=true",
                       "-p", "region_threshold:=0.0"], name="inference")
    maps, preds = {}, []
    node = ros_node.node
    node.create_subscription(HeightMap, "/robot1/elevation_map", lambda m: maps.__setitem__("r1", m), MAP_QOS)
    node.create_subscription(HeightMap, "/robot1/predicted_heightmap", preds.append, MAP_QOS)
    # wait until every node is up (they subscribe to what the player publishes)
    assert ros_node.spin_until(lambda: node.count_subscribers("/robot2/points") > 0
                               and node.count_subscribers("/robot1/peer_trajectories") > 0, 60.0)

    topics = [f"/{r}/{t}" for r in ("robot1", "robot2") for t in ("odom", "points")]
    player = spawn(["python", "-m", "ctramp_tools.player", str(recorded_bag), "--clock", "--rate", "2.0",
                    "--topics", *topics], name="player")
    assert ros_node.spin_until(lambda: player.poll() is not None, 90.0), player.log_path.read_text()
    assert player.returncode == 0, player.log_path.read_text()
    assert ros_node.spin_until(lambda: "r1" in maps and len(preds) > 0, 30.0), inference.log_path.read_text()

    observed = heightmap_from_msg(maps["r1"]).elevation
    assert np.count_nonzero(~np.isnan(observed)) > 2000, "robot1's replayed map is nearly empty"
    pred = heightmap_from_msg(preds[-1]).elevation
    assert pred.shape == observed.shape
    assert np.count_nonzero(~np.isnan(pred)) > np.count_nonzero(~np.isnan(observed))
    assert inference.poll() is None
