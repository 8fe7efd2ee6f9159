"""Dataset generation: typestore, bag writing, a small 3-environment run, resume and determinism."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from ctramp_datasets import GENERATOR_VERSION
from ctramp_common.bag_types import HEIGHTMAP, TRAJECTORY, ctramp_typestore, find_ctramp_msg_dir
from ctramp_datasets.bag_writer import BagWriter
from ctramp_datasets.cli import main, parse_seeds

SMALL = ["--sim-seconds", "12", "--cells", "128", "--lidar-steps", "180", "--no-progress"]


def read_bag(path: Path) -> list[tuple[str, int, bytes]]:
    with AnyReader([path]) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def test_typestore_hashes_match_the_built_interfaces() -> None:
    ts = ctramp_typestore()
    msg_dir = find_ctramp_msg_dir()
    for name in ("HeightMap", "Trajectory", "PeerTrajectoryUpdate"):
        sidecar = msg_dir / f"{name}.json"
        if not sidecar.is_file():
            pytest.skip("ctramp_msgs type-description JSON not installed (source tree only)")
        hashes = {h["type_name"]: h["hash_string"] for h in json.loads(sidecar.read_text())["type_hashes"]}
        assert ts.hash_rihs01(f"ctramp_msgs/msg/{name}") == hashes[f"ctramp_msgs/msg/{name}"]


def test_bag_writer_round_trip(tmp_path: Path) -> None:
    h = np.full((8, 6), np.nan, np.float32)
    h[2:5, 1:4] = np.arange(9, dtype=np.float32).reshape(3, 3)
    xy = np.array([[1.0, 2.0], [1.5, 2.5], [2.0, 3.5]], np.float32)
    with BagWriter(tmp_path / "b") as bag:
        bag.write_heightmap("/robot1/elevation_map", h, 0.25, 5.0)
        bag.write_trajectory("/robot1/trajectory", "robot1", np.array([0.0, 1.0, 2.0]), xy, 5.0)
        bag.write_odometry("/robot1/odom", "robot1", 0.1, (1, 2, 3), (0, 0, 0, 1), (0.5, 0, 0))
        bag.write_points("/robot1/points", np.ones((4, 3), np.float32), 0.1, "map")
    with AnyReader([tmp_path / "b"]) as reader:  # decodes with the bag's own definitions only
        msgs = {c.topic: (t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()}
        types = {c.topic: c.msgtype for c in reader.connections}
    assert types["/robot1/elevation_map"] == HEIGHTMAP and types["/robot1/trajectory"] == TRAJECTORY
    t, hm = msgs["/robot1/elevation_map"]
    assert t == 5_000_000_000 and (hm.width, hm.height) == (6, 8) and hm.resolution == 0.25
    np.testing.assert_array_equal(np.asarray(hm.data).reshape(8, 6), h)  # data[j * width + i]
    _, tr = msgs["/robot1/trajectory"]
    np.testing.assert_array_equal(np.stack([tr.x, tr.y], 1), xy)
    assert tr.robot_id == "robot1" and tr.header.stamp.sec == 2
    _, od = msgs["/robot1/odom"]
    assert od.pose.pose.position.z == 3.0 and od.child_frame_id == "robot1/base_link"
    _, pc = msgs["/robot1/points"]
    assert pc.width == 4 and pc.point_step == 12


def test_parse_seeds() -> None:
    assert parse_seeds("0:3") == [0, 1, 2]
    assert parse_seeds("5,1,0:2") == [0, 1, 5]
    for bad in ("3:3", "", "-1"):
        with pytest.raises(ValueError):
            parse_seeds(bad)


def test_help_exits_cleanly(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0 and "--seeds" in capsys.readouterr().out


def test_three_environments_read_back_resume_and_determinism(tmp_path: Path) -> None:
    out = tmp_path / "bags"
    assert main(["--out", str(out), "--seeds", "0:3", "--workers", "2", *SMALL]) == 0
    envs = sorted(out.iterdir())
    assert [p.name for p in envs] == ["env_000000", "env_000001", "env_000002"]
    for env in envs:
        done = json.loads((env / "DONE").read_text())
        assert done["generator_version"] == GENERATOR_VERSION and done["n_robots"] == 2
        assert (env / "metadata.yaml").is_file()
        with AnyReader([env]) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
            assert counts["/world/ground_truth"] == 1
            assert counts["/robot1/odom"] == counts["/robot2/odom"] == 121  # 10 Hz over 12 s, t = 0 included
            assert counts["/robot1/elevation_map"] == counts["/robot2/trajectory"] == 2  # every 5 s
            stamps: dict[str, list[int]] = {}
            for conn, t, raw in reader.messages():
                msg = reader.deserialize(raw, conn.msgtype)
                stamps.setdefault(conn.topic, []).append(t)
                if conn.topic == "/world/ground_truth":
                    assert (msg.width, msg.height) == (128, 128)
                    assert np.isfinite(msg.data).all()
                elif conn.topic.endswith("elevation_map"):
                    known = np.isfinite(msg.data).mean()
                    assert 0.01 < known < 1.0
                elif conn.topic.endswith("trajectory"):
                    assert len(msg.x) == len(msg.y) == len(msg.stamps) > 5
                    assert ((np.asarray(msg.x) > 0) & (np.asarray(msg.x) < 30)).all()
            for k in (1, 2):  # maps and trajectories are snapshots at the same stamps
                assert stamps[f"/robot{k}/elevation_map"] == stamps[f"/robot{k}/trajectory"]

    # resume: env 1 is made "partial" (no DONE, a stray file); envs 0 and 2 must be left alone
    original = read_bag(out / "env_000001")
    mtime0 = (out / "env_000000" / "DONE").stat().st_mtime_ns
    (out / "env_000001" / "DONE").unlink()
    (out / "env_000001" / "junk").write_text("partial")
    assert main(["--out", str(out), "--seeds", "0:3", "--workers", "1", *SMALL]) == 0
    assert (out / "env_000000" / "DONE").stat().st_mtime_ns == mtime0
    assert not (out / "env_000001" / "junk").exists()
    assert read_bag(out / "env_000001") == original  # same seed + options -> same bag


def test_with_points_and_ground_truth_costmap(tmp_path: Path) -> None:
    out = tmp_path / "bags"
    assert main(["--out", str(out), "--seeds", "5", "--workers", "1", "--with-points", "--costmap",
                 "ground_truth", "--sim-seconds", "3", "--cells", "128", "--lidar-steps", "90",
                 "--no-progress"]) == 0
    with AnyReader([out / "env_000005"]) as reader:
        conns = [c for c in reader.connections if c.topic == "/robot2/points"]
        assert conns and conns[0].msgtype == "sensor_msgs/msg/PointCloud2"
        for conn, _, raw in reader.messages(connections=conns):
            cloud = reader.deserialize(raw, conn.msgtype)
            pts = np.frombuffer(bytes(cloud.data), np.float32).reshape(-1, 3)
            assert cloud.header.frame_id == "robot2/lidar" and len(pts) == cloud.width > 0
            break


def test_bad_arguments_are_errors(tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--out", str(tmp_path), "--seeds", "0:2", "--robots", "1"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path), "--seeds", "0:2", "--sim-seconds", "0"])


def test_sensor_pose_follows_the_estimated_base_pose() -> None:
    from ctramp_common.transforms import yaw_to_quat
    from ctramp_datasets.episode import _sensor_pose_at
    from ctramp_sim.odometry import Pose3D

    true = Pose3D(np.array([1.0, 2.0, 0.1]), yaw_to_quat(0.3))
    r_true = true.rotation()
    sensor_pos = true.position + r_true @ np.array([0.1, 0.0, 0.2])
    assert _sensor_pose_at(true, true, r_true, sensor_pos)[1] is sensor_pos
    est = Pose3D(np.array([1.5, 1.0, 0.1]), yaw_to_quat(0.3 + np.pi / 2))
    rot, pos = _sensor_pose_at(est, true, r_true, sensor_pos)
    np.testing.assert_allclose(rot, est.rotation(), atol=1e-12)
    np.testing.assert_allclose(pos, est.position + est.rotation() @ [0.1, 0.0, 0.2], atol=1e-12)


def test_odom_noise_preset_makes_noisy_pose_data(tmp_path: Path) -> None:
    """--odom-noise bad: the robots map and report from a drifting estimate (odometry and
    trajectory differ from a noise-free run of the same seed); an unknown preset is an error."""
    args = ["--seeds", "3", "--workers", "1", "--sim-seconds", "4", "--cells", "128", "--lidar-steps", "90",
            "--costmap", "ground_truth", "--no-progress"]
    assert main(["--out", str(tmp_path / "clean"), *args]) == 0
    assert main(["--out", str(tmp_path / "noisy"), *args, "--odom-noise", "bad"]) == 0

    def odom_xy(bag: Path) -> np.ndarray:
        with AnyReader([bag]) as reader:
            conns = [c for c in reader.connections if c.topic == "/robot1/odom"]
            return np.array([[m.pose.pose.position.x, m.pose.pose.position.y]
                             for m in (reader.deserialize(raw, c.msgtype)
                                       for c, _, raw in reader.messages(connections=conns))])

    clean, noisy = odom_xy(tmp_path / "clean" / "env_000003"), odom_xy(tmp_path / "noisy" / "env_000003")
    assert clean.shape == noisy.shape and clean.shape[0] > 10
    offset = np.hypot(*(noisy - clean).T)
    assert 0.01 < np.median(offset) < 2.0     # white noise + drift of the 'bad' preset, not garbage
    with pytest.raises(SystemExit) as exc:
        main(["--out", str(tmp_path / "x"), *args, "--odom-noise", "foo"])
    assert exc.value.code == 2


@pytest.mark.slow  # two 60 s episodes, ~20 s
def test_a_long_episode_is_reproducible_with_single_threaded_opencv(tmp_path: Path) -> None:
    """Workers run OpenCV on one thread, where its exact distance transform used to vary in the
    last bit between calls; on this seed that changed robot2's path within 60 s (ctramp_navigation.distance)."""
    import cv2

    from ctramp_datasets.cli import build_parser, config_from_args
    from ctramp_datasets.episode import run_episode

    cfg = config_from_args(build_parser().parse_args(["--out", "x", "--seeds", "0", "--sim-seconds", "60"]))
    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        runs = [run_episode(1000002, tmp_path / f"run{k}", cfg) for k in range(2)]
    finally:
        cv2.setNumThreads(before)
    assert runs[0].distance_m == runs[1].distance_m and runs[0].known_fraction == runs[1].known_fraction
    assert read_bag(tmp_path / "run0") == read_bag(tmp_path / "run1")
