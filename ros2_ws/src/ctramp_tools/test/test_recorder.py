"""ctramp-record: split bag sequences (no rclpy) and a live recording finalised on SIGINT / SIGTERM."""
from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from ctramp_common.bag_types import ctramp_typestore
from ctramp_tools.bag_sequence import BagSequence, SplitConfig, bag_sequence_paths


def _string_cdr(ts, text: str) -> memoryview:
    return ts.serialize_cdr(ts.types["std_msgs/msg/String"](data=text), "std_msgs/msg/String")


def read_all(paths: list[Path]) -> list[tuple[str, int, object]]:
    out = []
    for path in paths:
        with AnyReader([path]) as reader:
            for conn, t_ns, raw in reader.messages():
                out.append((conn.topic, t_ns, reader.deserialize(raw, conn.msgtype)))
    return out


def test_split_by_size_keeps_every_message(tmp_path: Path) -> None:
    ts = ctramp_typestore()
    seq = BagSequence(tmp_path / "rec", ts, SplitConfig(max_bag_size_bytes=200))
    seq.add_topic("/chatter", "std_msgs/msg/String")
    for k in range(30):
        seq.write("/chatter", 1_000_000 * k, _string_cdr(ts, f"message {k:03d}"))
    seq.close()
    paths = bag_sequence_paths(tmp_path / "rec")
    assert len(paths) > 1 and paths == seq.paths
    assert all((p / "metadata.yaml").is_file() for p in paths)
    texts = [m.data for _, _, m in read_all(paths)]
    assert texts == [f"message {k:03d}" for k in range(30)]


def test_split_by_duration(tmp_path: Path) -> None:
    ts = ctramp_typestore()
    seq = BagSequence(tmp_path / "rec", ts, SplitConfig(max_bag_duration_s=1.0))
    seq.add_topic("/chatter", "std_msgs/msg/String")
    for k in range(10):  # 0.25 s apart -> 4 messages per bag
        seq.write("/chatter", 250_000_000 * k, _string_cdr(ts, str(k)))
    seq.close()
    per_bag = [len(read_all([p])) for p in seq.paths]
    assert per_bag == [4, 4, 2]


def test_existing_output_is_refused(tmp_path: Path) -> None:
    (tmp_path / "rec").mkdir()
    with pytest.raises(FileExistsError):
        BagSequence(tmp_path / "rec", ctramp_typestore())


def _wait_for_log(proc, text: str, ros_node, timeout_s: float = 30.0) -> bool:
    def seen() -> bool:
        return text in Path(proc.log_path).read_text(errors="replace") or proc.poll() is not None
    ros_node.spin_until(seen, timeout_s)
    return text in Path(proc.log_path).read_text(errors="replace")


@pytest.mark.ros
@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_recorder_finalises_bag_on_signal(stop_signal, tmp_path: Path, ros_node, spawn) -> None:
    from ctramp_msgs.msg import HeightMap
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    chatter_qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    map_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    chatter = ros_node.node.create_publisher(String, "/rec_test/chatter", chatter_qos)
    latched = ros_node.node.create_publisher(HeightMap, "/rec_test/map", map_qos)
    hm = HeightMap(resolution=0.5, width=3, height=2)
    hm.data = np.arange(6, dtype=np.float32).tolist()
    latched.publish(hm)  # before the recorder exists: only transient_local matching gets it

    out = tmp_path / "bag"
    proc = spawn([sys.executable, "-m", "ctramp_tools.recorder", "/rec_test/chatter",
                  "-e", "^/rec_test/ma", "-o", str(out), "--status-period", "0.1",
                  "--discovery-period", "0.2"], name="recorder",
                 env={"RCUTILS_LOGGING_BUFFERED_STREAM": "0"})
    assert ros_node.wait_for_subscriber("/rec_test/chatter", 30.0), Path(proc.log_path).read_text()
    n = 25
    for k in range(n):
        chatter.publish(String(data=f"hello {k}"))
    assert _wait_for_log(proc, f"status: {n + 1} messages", ros_node), Path(proc.log_path).read_text()

    os.killpg(proc.pid, stop_signal)
    assert proc.wait(timeout=30) == 0, Path(proc.log_path).read_text()
    assert (out / "metadata.yaml").is_file()
    msgs = read_all([out])
    texts = [m.data for topic, _, m in msgs if topic == "/rec_test/chatter"]
    assert texts == [f"hello {k}" for k in range(n)]
    maps = [m for topic, _, m in msgs if topic == "/rec_test/map"]
    assert len(maps) == 1 and maps[0].width == 3
    np.testing.assert_array_equal(maps[0].data, np.arange(6, dtype=np.float32))
    with AnyReader([out]) as reader:
        conn = next(c for c in reader.connections if c.topic == "/rec_test/map")
        assert conn.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"


@pytest.mark.ros
def test_sigkill_leaves_every_split_but_the_last_readable(tmp_path: Path, ros_node, spawn) -> None:
    """kill -9 mid-recording: each closed split is a complete bag (metadata.yaml + MCAP summary)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    chatter = ros_node.node.create_publisher(String, "/rec_kill/chatter",
                                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    out = tmp_path / "bag"
    proc = spawn([sys.executable, "-m", "ctramp_tools.recorder", "/rec_kill/chatter", "-o", str(out),
                  "--max-bag-duration", "0.5", "--discovery-period", "0.2"], name="recorder_kill")
    assert ros_node.wait_for_subscriber("/rec_kill/chatter", 30.0), Path(proc.log_path).read_text()
    sent = {"k": 0}

    def publish_until_three_splits_closed() -> bool:
        chatter.publish(String(data=f"m {sent['k']}"))
        sent["k"] += 1
        return len(bag_sequence_paths(out)) >= 4      # bag, bag_1, bag_2 closed; bag_3 open

    assert ros_node.spin_until(publish_until_three_splits_closed, 60.0), Path(proc.log_path).read_text()
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    paths = bag_sequence_paths(out)
    assert not (paths[-1] / "metadata.yaml").exists()  # the split being written when killed
    texts = [m.data for _, _, m in read_all(paths[:-1])]
    assert len(texts) > 3 and texts == [f"m {k}" for k in range(len(texts))]   # in order, nothing lost
    from ctramp_tools.player import readable_splits
    assert readable_splits(out) == paths[:-1]            # ctramp-play replays the closed splits


def test_default_split_is_bounded_in_time() -> None:
    from ctramp_tools.recorder import build_parser
    assert build_parser().parse_args(["-a"]).max_bag_duration == 60.0
