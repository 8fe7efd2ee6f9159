"""Real-robot swap: with no sim running, a recorded bag's odom and points are replayed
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


def test_run_stack_no_sim_end_to_end_with_record_and_log_dir(ros_node, spawn, recorded_bag, tiny_models,
                                                              tmp_path):
    """`run_stack.py --no-sim --record --log-dir` (not nodes started by hand): the replayed bag
    drives it to a prediction, nothing publishes cmd_vel, the recording is a readable bag and every
    child has its log file."""
    import os
    import signal
    import subprocess
    import sys
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    from ctramp_common.qos import MAP_QOS
    from ctramp_msgs.msg import HeightMap

    root = Path(__file__).resolve().parent.parent
    params = tmp_path / "params.yaml"
    params.write_text("/**/inference:\n  ros__parameters:\n    region_threshold: 0.0\n")
    bag, logs = tmp_path / "live_bag", tmp_path / "logs"
    log = open(tmp_path / "stack.log", "w+")
    stack = subprocess.Popen([sys.executable, str(root / "run_stack.py"), "--no-sim", "--robots", "2",
                              "--model-dir", str(tiny_models), "--params", str(params), "--comm-range", "60",
                              "--record", str(bag), "--log-dir", str(logs), "--duration", "200"],
                             stdout=log, stderr=subprocess.STDOUT, cwd=root, start_new_session=True,
                             env={**os.environ, "ROS_DOMAIN_ID": os.environ.get("ROS_DOMAIN_ID", "0")})
    preds = []
    node = ros_node.node
    node.create_subscription(HeightMap, "/robot1/predicted_heightmap", preds.append, MAP_QOS)
    try:
        assert ros_node.spin_until(lambda: node.count_subscribers("/robot2/points") > 0
                                   and node.count_subscribers("/robot1/peer_trajectories") > 0
                                   and node.count_subscribers("/robot1/predicted_heightmap") > 1, 90.0), \
            (tmp_path / "stack.log").read_text()[-3000:]
        topics = [f"/{r}/{t}" for r in ("robot1", "robot2") for t in ("odom", "points")]
        player = spawn(["python", "-m", "ctramp_tools.player", str(recorded_bag), "--rate", "2.0",
                        "--topics", *topics], name="player_no_sim")
        assert ros_node.spin_until(lambda: player.poll() is not None, 90.0), player.log_path.read_text()
        assert ros_node.spin_until(lambda: len(preds) > 0, 30.0), (tmp_path / "stack.log").read_text()[-3000:]
        assert node.count_publishers("/robot1/cmd_vel") == 0   # --no-sim without --navigate
        assert stack.poll() is None, (tmp_path / "stack.log").read_text()[-3000:]
    finally:
        if stack.poll() is None:
            os.killpg(stack.pid, signal.SIGINT)
        code = stack.wait(timeout=30)
        log.close()
    text = (tmp_path / "stack.log").read_text()
    assert code == 0, text[-3000:]
    assert "started sim" not in text and "navigator" not in text
    names = {p.name for p in logs.glob("*.log")}
    assert {"relay.log", "recorder.log"} <= names, names
    # one log per child process: robotN.log under the default --compose robot, else per node
    robot1 = [logs / n for n in ("robot1.log", "inference.robot1.log") if n in names]
    assert robot1 and "predicting with" in robot1[0].read_text(), names
    splits = [p for p in [bag, *sorted(tmp_path.glob("live_bag_*"))] if (p / "metadata.yaml").is_file()]
    assert splits, sorted(tmp_path.iterdir())
    with AnyReader(splits) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        conn = next(c for c in reader.connections if c.topic == "/robot1/predicted_heightmap")
        _, _, raw = next(iter(reader.messages(connections=[conn])))
        msg = reader.deserialize(raw, conn.msgtype)
    assert counts.get("/robot1/odom", 0) > 10 and counts.get("/robot1/elevation_map", 0) > 0, counts
    assert msg.width * msg.height == len(msg.data) > 0
