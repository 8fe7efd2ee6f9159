"""ctramp-bag-reindex: a split left by kill -9 becomes readable up to its last complete chunk.

Bags are written by the recorder's own code path (BagSequence over rosbags' writer); the kill is
simulated by removing metadata.yaml and cutting the .mcap inside a chunk, by SIGKILLing a process
that writes with BagSequence, and by SIGKILLing a live ctramp-record.
"""
from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import textwrap
from importlib.metadata import entry_points
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from ctramp_common.bag_types import ctramp_typestore
from ctramp_tools.bag_reindex import main as reindex
from ctramp_tools.bag_sequence import BagSequence, SplitConfig, bag_sequence_paths
from ctramp_tools.player import readable_splits

ZERO = QosTime(0, 0)
LATCHED = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
              ZERO, ZERO, QosLiveliness.AUTOMATIC, ZERO, False)
RELIABLE = Qos(QosHistory.KEEP_LAST, 100, QosReliability.RELIABLE, QosDurability.VOLATILE,
               ZERO, ZERO, QosLiveliness.AUTOMATIC, ZERO, False)


def _height_map_cdr(ts) -> bytes:
    """Serialized by rosbags, so the CDR padding is zeros and equal in every process."""
    t = ts.types
    pose = t["geometry_msgs/msg/Pose"](t["geometry_msgs/msg/Point"](0.0, 0.0, 0.0),
                                       t["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0))
    header = t["std_msgs/msg/Header"](t["builtin_interfaces/msg/Time"](0, 0), "map")
    none = np.zeros(0, np.float32)
    hm = t["ctramp_msgs/msg/HeightMap"](header, 0.5, 2, 1, pose, np.array([1.0, 2.0], np.float32), none, none)
    return bytes(ts.serialize_cdr(hm, "ctramp_msgs/msg/HeightMap"))


def write_recording(base: Path, n: int, compress: bool = False, split: SplitConfig = SplitConfig(),
                    payload_bytes: int = 20_000) -> list[tuple[str, int, bytes]]:
    """A latched map, then n chatter messages of ~payload_bytes (about 50 per 1 MiB chunk)."""
    ts = ctramp_typestore()
    seq = BagSequence(base, ts, split, compress=compress)
    seq.add_topic("/robot1/elevation_map", "ctramp_msgs/msg/HeightMap", [LATCHED])
    seq.add_topic("/chatter", "std_msgs/msg/String", [RELIABLE])
    written = [("/robot1/elevation_map", 1_000, _height_map_cdr(ts))]
    string = ts.types["std_msgs/msg/String"]
    for k in range(n):
        text = f"{k:05d} " + "x" * payload_bytes
        written.append(("/chatter", 2_000 + 10_000_000 * k,
                        bytes(ts.serialize_cdr(string(data=text), "std_msgs/msg/String"))))
    for topic, t_ns, raw in written:
        seq.write(topic, t_ns, raw)
    seq.close()
    return written


def read_back(paths: list[Path]) -> list[tuple[str, int, bytes]]:
    with AnyReader(paths) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def chunk_indexes(mcap: Path) -> list:
    with mcap.open("rb") as f:
        return make_reader(f).get_summary().chunk_indexes


def kill_mid_chunk(bag: Path, chunk: int) -> int:
    """Make ``bag`` look like a split its recorder was killed in: no metadata.yaml, the .mcap cut
    halfway into chunk ``chunk`` (0-based). Returns the end time of the last complete chunk."""
    mcap = bag / f"{bag.name}.mcap"
    ci = chunk_indexes(mcap)
    assert len(ci) > chunk >= 1
    (bag / "metadata.yaml").unlink()
    os.truncate(mcap, ci[chunk].chunk_start_offset + ci[chunk].chunk_length // 2)
    return ci[chunk - 1].message_end_time


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize("compress", [False, True], ids=["plain", "zstd"])
def test_cut_split_reads_back_up_to_its_last_complete_chunk(compress: bool, tmp_path: Path, capsys) -> None:
    base = tmp_path / "rec"
    written = write_recording(base, 200, compress=compress)
    last_ns = kill_mid_chunk(base, chunk=2)
    cut_size = (base / "rec.mcap").stat().st_size
    assert readable_splits(base) == [base] and "ctramp-bag-reindex" in capsys.readouterr().err

    assert reindex([str(base)]) == 0
    expected = [m for m in written if m[1] <= last_ns]
    assert 50 < len(expected) < len(written) - 50          # two whole chunks kept, the rest lost
    assert read_back([base]) == expected
    with AnyReader([base]) as reader:
        latched = next(c for c in reader.connections if c.topic == "/robot1/elevation_map")
        assert latched.ext.offered_qos_profiles == [LATCHED]
        assert reader.deserialize(expected[0][2], latched.msgtype).data.tolist() == [1.0, 2.0]
    info = yaml.safe_load((base / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == len(expected) and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["rec.mcap"]
    assert (base / "rec.mcap.truncated").stat().st_size == cut_size   # the original, kept
    assert "recovered" in capsys.readouterr().out
    assert readable_splits(base) == [base]
    assert reindex([str(base)]) == 0                          # a second run finds it complete


@pytest.mark.parametrize("given", ["base", "split", "file"])
def test_only_the_killed_split_is_rebuilt_and_the_recording_replays_whole(given: str, tmp_path: Path) -> None:
    base = tmp_path / "rec"
    written = write_recording(base, 300, split=SplitConfig(max_bag_duration_s=1.0))
    paths = bag_sequence_paths(base)
    assert len(paths) == 3
    closed = {p: digest(p / f"{p.name}.mcap") for p in paths[:-1]}
    last_ns = kill_mid_chunk(paths[-1], chunk=1)
    arg = {"base": base, "split": paths[-1], "file": paths[-1] / f"{paths[-1].name}.mcap"}[given]

    assert reindex([str(arg), "--no-backup"]) == 0
    assert {p: digest(p / f"{p.name}.mcap") for p in paths[:-1]} == closed
    assert not list(paths[-1].glob("*.truncated"))
    assert readable_splits(base) == paths
    assert read_back(paths) == [m for m in written if m[1] <= last_ns]


def test_rebuilt_metadata_equals_what_rosbags_writes(tmp_path: Path) -> None:
    base = tmp_path / "rec"
    write_recording(base, 60)
    original = yaml.safe_load((base / "metadata.yaml").read_text())
    before = digest(base / "rec.mcap")
    assert reindex([str(base)]) == 0                          # complete: left alone
    assert reindex([str(base), "--force"]) == 0
    assert yaml.safe_load((base / "metadata.yaml").read_text()) == original
    assert digest(base / "rec.mcap") == before and not list(base.glob("*.truncated"))


WRITER = textwrap.dedent("""
    import os, signal, sys
    sys.path.insert(0, sys.argv[3])
    from test_bag_reindex import write_recording
    from ctramp_tools import bag_sequence
    if sys.argv[2] == "kill":   # SIGKILL right after the last write, before the split is closed
        bag_sequence.BagSequence.close = lambda self: os.kill(os.getpid(), signal.SIGKILL)
    write_recording(bag_sequence.Path(sys.argv[1]), 180)
""")


def test_sigkilled_writer_loses_only_its_unflushed_chunk(tmp_path: Path) -> None:
    """A real kill -9 of a process writing with the recorder's BagSequence; the reference is the
    same recording closed normally, whose last chunk is the one the killed process held in memory."""
    here = str(Path(__file__).parent)
    ref, killed = tmp_path / "ref", tmp_path / "killed"
    subprocess.run([sys.executable, "-c", WRITER, str(ref), "close", here], check=True, timeout=120)
    proc = subprocess.run([sys.executable, "-c", WRITER, str(killed), "kill", here], timeout=120)
    assert proc.returncode == -signal.SIGKILL
    assert not (killed / "metadata.yaml").exists()

    assert reindex([str(killed)]) == 0
    last_complete_ns = chunk_indexes(ref / "ref.mcap")[-2].message_end_time
    expected = [m for m in read_back([ref]) if m[1] <= last_complete_ns]
    assert len(expected) > 100 and read_back([killed]) == expected


def test_file_cut_right_after_its_header_gives_an_empty_bag(tmp_path: Path) -> None:
    from mcap.writer import Writer
    bag = tmp_path / "rec"
    bag.mkdir()
    with (bag / "rec.mcap").open("wb") as f:
        Writer(f).start(profile="ros2", library="test")
    assert reindex([str(bag)]) == 0
    assert read_back([bag]) == []


BAD_FILES = {"not-mcap": "not an MCAP file", "cut-in-magic": "cut inside its MCAP header",
             "cut-in-header": "cut inside its MCAP header", "empty": "empty file",
             "other-profile": "of profile 'x', not 'ros2'"}


@pytest.mark.parametrize("content", sorted(BAD_FILES))
def test_bad_file_exits_2_and_names_it(content: str, tmp_path: Path, capsys) -> None:
    from mcap.writer import Writer
    write_recording(tmp_path / "good", 1)
    head = (tmp_path / "good" / "good.mcap").read_bytes()[:40]
    with (tmp_path / "other.mcap").open("wb") as f:
        Writer(f).start(profile="x", library="test")
    data = {"not-mcap": b"ROS bag, but not MCAP\n" * 20, "cut-in-magic": head[:5],
            "cut-in-header": head[:20], "empty": b"",
            "other-profile": (tmp_path / "other.mcap").read_bytes()}[content]
    bag = tmp_path / "rec"
    bag.mkdir()
    (bag / "rec.mcap").write_bytes(data)
    assert reindex([str(bag)]) == 2
    err = capsys.readouterr().err
    assert f"{bag / 'rec.mcap'}: " in err and BAD_FILES[content] in err, err
    assert sorted(p.name for p in bag.iterdir()) == ["rec.mcap"]   # no metadata, no leftovers
    assert (bag / "rec.mcap").read_bytes() == data


def test_nothing_to_reindex_exits_2(tmp_path: Path, capsys) -> None:
    (tmp_path / "empty").mkdir()
    assert reindex([str(tmp_path / "empty")]) == 2
    assert "nothing to reindex" in capsys.readouterr().err
    assert reindex([str(tmp_path / "missing")]) == 2
    assert "no such bag" in capsys.readouterr().err


def test_console_script_is_installed() -> None:
    scripts = {e.name: e.value for e in entry_points(group="console_scripts")}
    assert scripts.get("ctramp-bag-reindex") == "ctramp_tools.bag_reindex:main"


@pytest.mark.ros
def test_killed_recorder_loses_only_its_last_chunk(tmp_path: Path, ros_node, spawn) -> None:
    """kill -9 of a live ctramp-record; reindex; every message but those of the unflushed chunk."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    chatter = ros_node.node.create_publisher(String, "/rec_reindex/chatter",
                                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    out = tmp_path / "bag"
    proc = spawn([sys.executable, "-m", "ctramp_tools.recorder", "/rec_reindex/chatter", "-o", str(out),
                  "--discovery-period", "0.2", "--status-period", "0.2"], name="recorder",
                 env={"RCUTILS_LOGGING_BUFFERED_STREAM": "0"})
    assert ros_node.wait_for_subscriber("/rec_reindex/chatter", 30.0), proc.log_path.read_text()
    n, size = 80, 50_000                                      # ~4 MB: three 1 MiB chunks written
    sent = [f"{k:03d} " + "y" * size for k in range(n)]
    for text in sent:
        chatter.publish(String(data=text))
    assert ros_node.spin_until(lambda: f"status: {n} messages" in proc.log_path.read_text(), 30.0), \
        proc.log_path.read_text()
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    assert not (out / "metadata.yaml").exists()

    assert reindex([str(out)]) == 0
    assert readable_splits(out) == [out]
    with AnyReader([out]) as reader:
        texts = [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages()]
    per_chunk = 2**20 // size + 1
    assert texts == sent[:len(texts)] and 0 < n - len(texts) <= per_chunk


@pytest.mark.ros
def test_player_replays_every_split_after_reindex(tmp_path: Path, ros_node, spawn) -> None:
    """ctramp-play publishes every message of every split, the reindexed last one included."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String

    base = tmp_path / "rec"
    written = write_recording(base, 300, split=SplitConfig(max_bag_duration_s=1.0))
    paths = bag_sequence_paths(base)
    last_ns = kill_mid_chunk(paths[-1], chunk=1)
    assert reindex([str(base)]) == 0
    expected = [m for m in written if m[1] <= last_ns]
    last_text = deserialize_message(expected[-1][2], String).data[:5]   # from the reindexed split
    received: list[str] = []
    ros_node.node.create_subscription(String, "/chatter", lambda m: received.append(m.data[:5]),
                                      QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    player = spawn(["python", "-m", "ctramp_tools.player", str(base), "--rate", "2.0",
                    "--start-delay", "2.0"], name="player")
    assert ros_node.spin_until(lambda: player.poll() is not None, 60.0), player.log_path.read_text()
    log = player.log_path.read_text()
    assert player.returncode == 0 and "skipping" not in log, log
    assert f"published {len(expected)} messages" in log, log
    assert ros_node.spin_until(lambda: received[-1:] == [last_text], 10.0), received[-3:]
