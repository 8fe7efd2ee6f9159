"""PeerTrajectoryReceiver: reassembly under duplicates, reordering, gaps; validation."""
from __future__ import annotations

import array
from types import SimpleNamespace

import numpy as np
import pytest

from ctramp_relay.trajectory_receiver import AddResult, PeerTrajectoryReceiver

N = 300
XS = np.arange(N, dtype=np.float32) * 0.5
YS = -np.arange(N, dtype=np.float32)
STAMPS = np.arange(N, dtype=np.float64) * 0.1


def segment(rx: PeerTrajectoryReceiver, lo: int, hi: int, peer: str = "robot2", **kw) -> AddResult:
    return rx.add(peer, lo, XS[lo:hi], YS[lo:hi], None, STAMPS[lo:hi], total_points=kw.pop("total", N), **kw)


def test_in_order_segments_reassemble_and_version_counts_growth() -> None:
    rx = PeerTrajectoryReceiver(self_id="robot1")
    assert rx.version("robot2") == 0 and rx.trajectory("robot2").shape == (0, 2)
    for k, lo in enumerate(range(0, N, 100)):
        result = segment(rx, lo, lo + 100, sequence=k)
        assert result == AddResult(True, 100, "")
        assert rx.version("robot2") == k + 1
    traj = rx.trajectory("robot2")
    assert traj.shape == (N, 2) and traj.dtype == np.float32
    np.testing.assert_array_equal(traj[:, 0], XS)
    np.testing.assert_array_equal(rx.stamps("robot2"), STAMPS)
    assert rx.is_complete("robot2") and rx.gaps("robot2") == [] and rx.peers() == ["robot2"]


def test_duplicates_never_double_count() -> None:
    rx = PeerTrajectoryReceiver()
    segment(rx, 0, 150, sequence=0)
    version = rx.version("robot2")
    dup = segment(rx, 0, 150, sequence=0)
    assert dup.accepted and dup.new_points == 0 and dup.reason == "duplicate"
    assert rx.version("robot2") == version  # no growth, no re-prediction
    overlap = segment(rx, 100, 200, sequence=1)
    assert overlap.new_points == 50 and rx.known_count("robot2") == 200 == rx.contiguous_length("robot2")


def test_reordered_segments_with_gap_then_fill() -> None:
    rx = PeerTrajectoryReceiver()
    order = [(200, 300), (0, 50), (120, 180)]
    for seq, (lo, hi) in enumerate(order):
        assert segment(rx, lo, hi, sequence=seq).accepted
    assert rx.contiguous_length("robot2") == 50
    assert rx.gaps("robot2") == [(50, 120), (180, 200)]
    points, known = rx.all_points("robot2")
    assert points.shape == (300, 2) and known.sum() == 210 == rx.known_count("robot2")
    assert np.isnan(points[~known]).all()
    np.testing.assert_array_equal(points[known, 0], XS[known])
    segment(rx, 50, 120, sequence=3)
    assert rx.contiguous_length("robot2") == 180
    segment(rx, 170, 200, sequence=4)  # fills the last gap, overlaps a known segment
    assert rx.contiguous_length("robot2") == 300 and rx.is_complete("robot2")
    np.testing.assert_array_equal(rx.trajectory("robot2")[:, 1], YS)


def test_random_shuffled_duplicated_delivery_converges() -> None:
    rng = np.random.default_rng(0)
    chunks = [(lo, min(N, lo + 23)) for lo in range(0, N, 23)]
    deliveries = chunks + [chunks[i] for i in rng.integers(0, len(chunks), 15)]
    rx = PeerTrajectoryReceiver()
    shuffled = [deliveries[i] for i in rng.permutation(len(deliveries))]
    total_new = sum(segment(rx, lo, hi).new_points for lo, hi in shuffled)
    assert total_new == N and rx.is_complete("robot2")
    np.testing.assert_array_equal(rx.trajectory("robot2")[:, 0], XS)


def test_late_full_message_does_not_reset_but_newer_short_full_does() -> None:
    rx = PeerTrajectoryReceiver()
    segment(rx, 0, 100, sequence=0, total=100, full=True)
    segment(rx, 100, 300, sequence=1)
    late = segment(rx, 0, 100, sequence=0, total=100, full=True)
    assert late.accepted and late.new_points == 0 and rx.contiguous_length("robot2") == 300
    version = rx.version("robot2")
    restart = rx.add("robot2", 0, [1.0, 2.0], [3.0, 4.0], None, [0.0, 0.1], total_points=2, full=True, sequence=5)
    assert restart.accepted and restart.reason == "reset" and restart.new_points == 2
    assert rx.contiguous_length("robot2") == 2 and rx.version("robot2") > version
    np.testing.assert_array_equal(rx.trajectory("robot2"), [[1.0, 3.0], [2.0, 4.0]])


def test_chunked_restart_resets_on_shrunk_total() -> None:
    rx = PeerTrajectoryReceiver()
    segment(rx, 0, 300, sequence=3)
    first = rx.add("robot2", 0, [9.0] * 10, [9.0] * 10, total_points=20, full=False, sequence=4)
    assert first.reason == "reset" and rx.contiguous_length("robot2") == 10
    assert rx.add("robot2", 10, [8.0] * 10, [8.0] * 10, total_points=20, sequence=5).new_points == 10
    assert rx.is_complete("robot2") and rx.known_count("robot2") == 20
    late = rx.add("robot2", 0, XS[:20], YS[:20], total_points=300, sequence=2)  # older sequence: no reset
    assert late.accepted and late.new_points == 0 and rx.trajectory("robot2")[0, 0] == 9.0


def test_three_dimensional_trajectories_and_z_mismatch() -> None:
    rx = PeerTrajectoryReceiver()
    assert rx.add("robot3", 0, [0.0, 1.0], [0.0, 1.0], [0.5, 0.6]).accepted
    assert rx.trajectory("robot3").shape == (2, 3)
    bad = rx.add("robot3", 2, [2.0], [2.0])
    assert not bad.accepted and "z mismatch" in bad.reason and rx.known_count("robot3") == 2


@pytest.mark.parametrize("kwargs, reason", [
    (dict(source_robot_id="robot2", first_index=0, x=[], y=[]), "empty segment"),
    (dict(source_robot_id="robot2", first_index=0, x=[0.0, np.nan], y=[0.0, 1.0]), "non-finite point: x[1]"),
    (dict(source_robot_id="robot2", first_index=0, x=[0.0], y=[0.0], stamps=[np.inf]), "non-finite point: stamps[0]"),
    (dict(source_robot_id="robot2", first_index=0, x=[0.0, 1.0], y=[0.0]), "length mismatch"),
    (dict(source_robot_id="robot2", first_index=0, x=[0.0], y=[0.0], z=[1.0, 2.0]), "length mismatch"),
    (dict(source_robot_id="robot2", first_index=0, x=[0.0], y=[0.0], total_points=10**9), "absurd length"),
    (dict(source_robot_id="robot2", first_index=200_000, x=[0.0], y=[0.0]), "absurd length"),
    (dict(source_robot_id="robot2", first_index=-1, x=[0.0], y=[0.0]), "negative first_index"),
    (dict(source_robot_id="robot2", first_index=5, x=[0.0], y=[0.0], total_points=3), "inconsistent total_points"),
    (dict(source_robot_id="robot9", first_index=0, x=[0.0], y=[0.0]), "unknown robot id"),
    (dict(source_robot_id="robot1", first_index=0, x=[0.0], y=[0.0]), "update from self"),
    (dict(source_robot_id="", first_index=0, x=[0.0], y=[0.0]), "empty source_robot_id"),
    (dict(source_robot_id="robot2", first_index=0, x=[0.0], y=[0.0], destination_robot_id="robot3"),
     "wrong destination"),
])
def test_malformed_input_rejected_without_losing_held_points(kwargs: dict, reason: str) -> None:
    rx = PeerTrajectoryReceiver(allowed_peers={"robot2", "robot3"}, self_id="robot1")
    segment(rx, 0, 100)
    result = rx.add(**kwargs)
    assert not result.accepted and result.new_points == 0 and reason in result.reason
    assert rx.known_count("robot2") == 100 and rx.contiguous_length("robot2") == 100
    assert sum(rx.rejections.values()) == 1


def test_add_msg_takes_message_shaped_objects() -> None:
    seg = SimpleNamespace(first_index=0, robot_id="robot2", x=array.array("f", [1.0, 2.0]),
                          y=array.array("f", [3.0, 4.0]), z=array.array("f"), stamps=array.array("d", [0.0, 0.1]))
    msg = SimpleNamespace(source_robot_id="robot2", destination_robot_id="robot1", sequence=0, total_points=2,
                          full=True, segment=seg)
    rx = PeerTrajectoryReceiver(self_id="robot1")
    assert rx.add_msg(msg) == AddResult(True, 2, "")
    seg.robot_id = "robot3"
    assert "segment robot_id mismatch" in rx.add_msg(msg).reason
    assert "malformed message" in rx.add_msg(SimpleNamespace(source_robot_id="robot2")).reason


def test_add_msg_with_real_message_class() -> None:
    from ctramp_msgs.msg import PeerTrajectoryUpdate

    msg = PeerTrajectoryUpdate(source_robot_id="robot2", destination_robot_id="robot1", total_points=3, full=True)
    msg.segment.robot_id = "robot2"
    msg.segment.x = array.array("f", [0.0, 1.0, 2.0])
    msg.segment.y = array.array("f", [0.0, 1.0, 2.0])
    msg.segment.stamps = array.array("d", [0.0, 1.0, 2.0])
    rx = PeerTrajectoryReceiver(self_id="robot1")
    assert rx.add_msg(msg).new_points == 3 and rx.trajectory("robot2").shape == (3, 2)
