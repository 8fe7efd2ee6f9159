"""Radio core: range gating, acknowledged delivery, faults and accounting (no rclpy)."""
from __future__ import annotations

import numpy as np
import pytest

from ctramp_relay.trajectory_receiver import PeerTrajectoryReceiver
from ctramp_relay import RadioConfig, RadioNetwork, RangeGate, Transmission

DT_S = 0.2  # 5 Hz tick


def line_trajectory(n: int, offset: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    k = np.arange(n, dtype=np.float64)
    return k * 0.1, offset + 0.05 * k, 0.02 * k


def feed(rx: PeerTrajectoryReceiver, tx: Transmission) -> None:
    result = rx.add(tx.source_robot_id, tx.first_index, tx.x, tx.y, tx.z, tx.stamps, tx.total_points,
                    tx.full, tx.sequence, tx.destination_robot_id)
    assert result.accepted, result.reason


class Team:
    """Two robots, a network and one receiver per robot, driven tick by tick."""

    def __init__(self, config: RadioConfig, n_points: int = 500) -> None:
        self.net = RadioNetwork(["robot1", "robot2"], config)
        self.rx = {r: PeerTrajectoryReceiver(self_id=r, allowed_peers={"robot1", "robot2"})
                   for r in ("robot1", "robot2")}
        self.t_s = 0.0
        self.delivered: list[Transmission] = []
        for rid, off in (("robot1", 0.0), ("robot2", 50.0)):
            s, x, y = line_trajectory(n_points, off)
            assert self.net.update_trajectory(rid, 0, s, x, y).accepted

    def place(self, x2: float) -> None:
        self.net.update_position("robot1", 0.0, 0.0)
        self.net.update_position("robot2", x2, 0.0)

    def tick(self) -> list[Transmission]:
        out = self.net.tick(self.t_s)
        self.t_s += DT_S
        for tx in out:
            feed(self.rx[tx.destination_robot_id], tx)
        self.delivered.extend(out)
        return out

    def run(self, ticks: int) -> None:
        for _ in range(ticks):
            self.tick()


def test_range_gate_hysteresis() -> None:
    gate = RangeGate(10.0, 0.5)
    assert [gate.update(d) for d in (12.0, 10.2, 10.0, 10.4, 10.5, 10.51, 10.2, 9.9)] == [
        False, False, True, True, True, False, False, True]
    assert gate.openings == 2
    assert gate.update(float("nan")) is False and gate.update(None) is False


def test_delivery_starts_within_range_and_not_before() -> None:
    team = Team(RadioConfig(comm_range_m=10.0, hysteresis_m=0.5))
    for x2 in np.arange(30.0, 10.0, -1.0):  # approaching, still out of range
        team.place(float(x2))
        assert team.tick() == []
    team.place(10.0)
    first = team.tick()
    assert {(t.source_robot_id, t.destination_robot_id) for t in first} == {("robot1", "robot2"), ("robot2", "robot1")}
    assert all(t.full and t.first_index == 0 and t.total_points == 500 for t in first)
    np.testing.assert_allclose(team.rx["robot1"].trajectory("robot2")[:, 0], 50.0 + 0.05 * np.arange(500), rtol=1e-6)
    assert team.rx["robot1"].is_complete("robot2") and team.rx["robot2"].is_complete("robot1")


def test_only_new_points_afterwards_and_stops_when_apart() -> None:
    team = Team(RadioConfig())
    team.place(5.0)
    team.run(2)
    s, x, y = line_trajectory(520, 50.0)
    team.net.update_trajectory("robot2", 0, s, x, y)  # full trajectory republished, 20 new points
    to_robot1 = [t for t in team.tick() if t.destination_robot_id == "robot1"]
    assert [(t.first_index, t.n_points, t.full) for t in to_robot1] == [(500, 20, False)]
    team.place(10.4)  # inside the hysteresis band: still open
    team.run(1)
    assert team.net.in_range("robot1", "robot2")
    team.place(10.6)  # beyond c + h: closed
    s, x, y = line_trajectory(600, 50.0)
    team.net.update_trajectory("robot2", 0, s, x, y)
    before = len(team.delivered)
    team.run(5)
    assert len(team.delivered) == before and team.rx["robot1"].contiguous_length("robot2") == 520
    team.place(9.0)  # next contact catches up on what was missed
    caught_up = [t for t in team.tick() if t.destination_robot_id == "robot1"]
    assert [(t.first_index, t.n_points) for t in caught_up] == [(520, 80)]
    assert team.rx["robot1"].contiguous_length("robot2") == 600
    assert team.net.links[("robot2", "robot1")].stats.contacts == 2


def test_thirty_percent_drop_converges_to_full_trajectory() -> None:
    team = Team(RadioConfig(drop_probability=0.3, max_points_per_msg=40, seed=7), n_points=1000)
    team.place(3.0)
    team.run(40)
    link = team.net.links[("robot2", "robot1")]
    assert link.stats.messages_dropped > 0  # the fault model was exercised
    assert team.rx["robot1"].is_complete("robot2") and team.rx["robot1"].known_count("robot2") == 1000
    assert link.points_pending == 0
    # Resends go only after drops: every delivered point arrived exactly once.
    assert link.stats.points_delivered == 1000
    assert link.stats.points_sent > 1000


def test_fault_model_is_deterministic_per_seed() -> None:
    def trace(seed: int) -> list[tuple[int, int, int]]:
        team = Team(RadioConfig(drop_probability=0.3, max_points_per_msg=30, seed=seed))
        team.place(2.0)
        team.run(15)
        return [(t.sequence, t.first_index, t.n_points) for t in team.delivered]

    assert trace(3) == trace(3)
    assert trace(3) != trace(4)


def test_latency_delays_and_closing_link_loses_in_flight_messages() -> None:
    team = Team(RadioConfig(latency_s=0.5))
    team.place(5.0)
    assert team.tick() == [] and team.tick() == [] and team.tick() == []  # t = 0, 0.2, 0.4
    arrived = team.tick()  # t = 0.6 >= 0 + 0.5
    assert len(arrived) == 2 and all(t.send_time_s == 0.0 for t in arrived)

    team2 = Team(RadioConfig(latency_s=0.5))
    team2.place(5.0)
    team2.tick()  # sent at t = 0
    team2.place(40.0)  # link closes while the messages are in the air
    team2.run(5)
    link = team2.net.links[("robot2", "robot1")]
    assert link.stats.messages_lost_out_of_range == 1 and link.points_pending == 500
    team2.place(5.0)
    team2.run(4)
    assert team2.rx["robot1"].is_complete("robot2")


def test_bandwidth_cap_chunks_and_spreads_over_ticks() -> None:
    cfg = RadioConfig(bandwidth_bytes_per_s=2000.0, bandwidth_burst_s=1.0, max_points_per_msg=50)
    team = Team(cfg, n_points=500)
    team.place(5.0)
    first = [t for t in team.tick() if t.destination_robot_id == "robot1"]
    assert 1 <= len(first) < 10 and all(t.n_points <= 50 for t in first)
    team.run(30)
    assert team.rx["robot1"].is_complete("robot2")
    link = team.net.links[("robot2", "robot1")]
    # Spent at most the burst plus the refill over the elapsed time, plus one message of debt.
    one_msg = max(t.wire_bytes for t in team.delivered)
    assert link.stats.bytes_sent <= 2000.0 * (1.0 + 30 * DT_S) + one_msg


def test_dropout_segments_leave_permanent_gaps_without_endless_resends() -> None:
    team = Team(RadioConfig(dropout_segments_frac=((0.2, 0.3),)), n_points=500)
    team.place(5.0)
    team.run(10)
    rx = team.rx["robot1"]
    assert rx.contiguous_length("robot2") == 100 and rx.gaps("robot2") == [(100, 150)]
    points, known = rx.all_points("robot2")
    assert known.sum() == 450 and np.isnan(points[100:150]).all()
    link = team.net.links[("robot2", "robot1")]
    assert link.points_abandoned == 50 and link.points_pending == 0
    sent_after = link.stats.messages_sent
    team.run(10)
    assert link.stats.messages_sent == sent_after  # moved on: nothing is resent


def test_random_dropout_blocks_are_the_same_for_every_destination() -> None:
    net = RadioNetwork(["robot1", "robot2", "robot3"],
                       RadioConfig(dropout_probability=0.3, dropout_block_points=20, seed=1))
    s, x, y = line_trajectory(400)
    for r in net.robot_ids:
        net.update_trajectory(r, 0, s, x, y)
        net.update_position(r, 0.0, 0.0)
    held: dict[tuple[str, str], np.ndarray] = {}
    rx = {r: PeerTrajectoryReceiver(self_id=r) for r in net.robot_ids}
    for k in range(3):
        for tx in net.tick(k * DT_S):
            feed(rx[tx.destination_robot_id], tx)
    for dst in ("robot2", "robot3"):
        held[("robot1", dst)] = rx[dst].all_points("robot1")[1]
    a, b = held[("robot1", "robot2")], held[("robot1", "robot3")]
    assert np.array_equal(a, b) and 0 < (~a).sum() < 400 and (~a).sum() % 20 == 0


def test_accounting_compares_with_heightmaps() -> None:
    team = Team(RadioConfig(), n_points=500)
    team.place(5.0)
    team.run(3)
    report = team.net.link_report("robot2", "robot1")
    assert report["send_events"] == 1 and report["heightmap_equivalent_bytes"] == 262_248
    assert report["bytes_sent_estimated"] == report["bytes_delivered_estimated"] == team.delivered[0].wire_bytes
    assert report["bytes_sent_estimated"] == 112 + 500 * 16  # header/ids + stamp, x, y per point
    assert report["heightmap_to_trajectory_ratio"] > 30


@pytest.mark.parametrize("chunk, expected", [(2000, [(0, 40, True)]), (16, [(0, 16, False), (16, 16, False),
                                                                           (32, 8, False)])])
def test_source_restart_resets_the_link_and_sends_full_again(chunk: int, expected: list) -> None:
    team = Team(RadioConfig(max_points_per_msg=chunk), n_points=300)
    team.place(5.0)
    team.run(2)
    s, x, y = line_trajectory(40, 7.0)
    result = team.net.update_trajectory("robot2", 0, s, x, y)
    assert result.accepted and result.reset
    again = [t for t in team.tick() if t.destination_robot_id == "robot1"]
    assert [(t.first_index, t.n_points, t.full) for t in again] == expected
    rx = team.rx["robot1"]
    assert rx.contiguous_length("robot2") == 40
    np.testing.assert_allclose(rx.trajectory("robot2")[:, 0], x.astype(np.float32))


@pytest.mark.parametrize("fields, reason", [
    (dict(first_index=0, stamps=[], x=[], y=[]), "empty"),
    (dict(first_index=0, stamps=[0.0, 1.0], x=[0.0, np.nan], y=[0.0, 1.0]), "non-finite point: x[1]"),
    (dict(first_index=0, stamps=[0.0], x=[0.0, 1.0], y=[0.0, 1.0]), "stamps has 1"),
    (dict(first_index=0, stamps=None, x=[0.0, 1.0], y=[0.0]), "length mismatch"),
    (dict(first_index=99_999, stamps=None, x=[0.0, 1.0], y=[0.0, 1.0]), "absurd length"),
    (dict(first_index=400, stamps=None, x=[0.0], y=[0.0]), "gap"),
])
def test_malformed_trajectories_rejected_and_held_data_kept(fields: dict, reason: str) -> None:
    team = Team(RadioConfig(), n_points=300)
    result = team.net.update_trajectory("robot2", **fields)
    assert not result.accepted and reason in result.reason
    assert team.net.stores["robot2"].length == 300
    team.place(5.0)
    team.run(2)
    assert team.rx["robot1"].is_complete("robot2")


def test_unknown_robots_and_bad_positions_rejected() -> None:
    net = RadioNetwork(["robot1", "robot2"])
    assert "unknown robot id" in net.update_trajectory("robot9", 0, None, [0.0], [0.0]).reason
    assert "robot_id 'robot1'" in net.update_trajectory("robot2", 0, None, [0.0], [0.0],
                                                        claimed_robot_id="robot1").reason
    assert "unknown robot id" in net.update_position("robot7", 0.0, 0.0)
    assert "non-finite" in net.update_position("robot1", float("inf"), 0.0)
    assert net.distance_m("robot1", "robot2") is None and net.tick(0.0) == []
    with pytest.raises(ValueError, match="robot_ids"):
        RadioNetwork(["robot1"])


@pytest.mark.parametrize("kwargs, name", [
    (dict(comm_range_m=0.0), "comm_range_m"), (dict(hysteresis_m=-1.0), "hysteresis_m"),
    (dict(drop_probability=1.5), "drop_probability"), (dict(latency_s=-0.1), "latency_s"),
    (dict(max_points_per_msg=0), "max_points_per_msg"),
    (dict(dropout_segments_frac=((0.5, 0.2),)), "dropout_segments_frac"),
    (dict(dropout_probability=float("nan")), "dropout_probability"),
])
def test_config_validation_names_the_field(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        RadioConfig(**kwargs)


def test_resync_resends_whole_trajectory_to_a_restarted_receiver_with_exact_accounting() -> None:
    team = Team(RadioConfig(comm_range_m=10.0, max_points_per_msg=200, seed=3), n_points=500)
    team.place(5.0)
    team.run(3)
    link = team.net.links[("robot2", "robot1")]
    assert team.rx["robot1"].contiguous_length("robot2") == 500
    before = dict(link.stats.__dict__)
    team.rx["robot1"] = PeerTrajectoryReceiver(self_id="robot1")        # the receiver restarted empty
    team.net.update_position("robot2", 30.0, 0.0)                        # out of range: nothing is sent
    assert team.net.resync("robot1") == 500                              # robot2 -> robot1 only
    team.run(3)
    assert team.rx["robot1"].contiguous_length("robot2") == 0 and link.points_pending == 500
    team.place(5.0)                                                      # back in range: whole trajectory again
    team.run(3)
    rx = team.rx["robot1"]
    assert rx.contiguous_length("robot2") == 500 and rx.is_complete("robot2")
    report = team.net.link_report("robot2", "robot1")
    assert report["resyncs"] == 1 and report["points_resent"] == 500
    assert report["points_delivered_distinct"] == 500 and report["points_pending"] == 0
    s = link.stats
    assert s.points_sent == before["points_sent"] + 500 and s.points_delivered == before["points_delivered"] + 500
    assert s.messages_sent == before["messages_sent"] + 3 and s.messages_delivered == before["messages_delivered"] + 3
    assert s.bytes_delivered > before["bytes_delivered"] and s.bytes_sent == s.bytes_delivered
    # robot1 -> robot2 was not resynced; new points after the resync are not counted as resent.
    assert team.net.link_report("robot1", "robot2")["points_resent"] == 0
    s2, x2, y2 = line_trajectory(520, 50.0)
    assert team.net.update_trajectory("robot2", 0, s2, x2, y2).accepted
    team.run(2)
    assert rx.contiguous_length("robot2") == 520 and team.net.link_report("robot2", "robot1")["points_resent"] == 500
    with pytest.raises(KeyError):
        team.net.resync("robot9")


def test_resync_with_drops_counts_every_resent_transmission() -> None:
    team = Team(RadioConfig(drop_probability=0.3, max_points_per_msg=50, seed=1), n_points=300)
    team.place(5.0)
    team.run(40)
    link = team.net.links[("robot1", "robot2")]
    assert link.points_delivered_now == 300
    sent_before = link.stats.points_sent
    team.rx["robot2"] = PeerTrajectoryReceiver(self_id="robot2")
    team.net.resync("robot2")
    team.run(40)
    assert team.rx["robot2"].contiguous_length("robot1") == 300
    dropped_points = link.stats.points_sent - sent_before - 300
    assert link.stats.points_resent == 300 + dropped_points >= 300


def test_restarted_relay_keeps_sequences_increasing_so_a_source_restart_is_still_seen() -> None:
    from ctramp_relay.network import incarnation_sequence_base

    cfg = RadioConfig(comm_range_m=10.0, latency_s=0.0)
    first_run = Team(cfg, n_points=300)
    first_run.net = RadioNetwork(["robot1", "robot2"], cfg, incarnation_sequence_base(1_000.0))
    for rid, off in (("robot1", 0.0), ("robot2", 50.0)):
        assert first_run.net.update_trajectory(rid, 0, *line_trajectory(300, off)).accepted
    first_run.place(5.0)
    first_run.run(20)
    rx = first_run.rx["robot1"]
    assert rx.contiguous_length("robot2") == 300
    last_seq = max(tx.sequence for tx in first_run.delivered if tx.source_robot_id == "robot2")
    # The relay restarts 3 s later, and robot2 has restarted its recording (20 points).
    second = RadioNetwork(["robot1", "robot2"], cfg, incarnation_sequence_base(1_003.0))
    s, x, y = line_trajectory(20, 90.0)
    assert second.update_trajectory("robot2", 0, s, x, y).accepted
    second.update_position("robot1", 0.0, 0.0)
    second.update_position("robot2", 5.0, 0.0)
    out = [tx for t in range(5) for tx in second.tick(t * DT_S) if tx.destination_robot_id == "robot1"]
    assert out and min(tx.sequence for tx in out) > last_seq
    results = [rx.add(tx.source_robot_id, tx.first_index, tx.x, tx.y, tx.z, tx.stamps, tx.total_points,
                      tx.full, tx.sequence, tx.destination_robot_id) for tx in out]
    assert results[0].reason == "reset"
    np.testing.assert_allclose(rx.trajectory("robot2")[:, 1], y.astype(np.float32))


def test_sequence_base_is_checked() -> None:
    from ctramp_relay.network import incarnation_sequence_base

    assert incarnation_sequence_base(1.5) == 1_500_000
    for bad in (float("nan"), -1.0, float("inf")):
        with pytest.raises(ValueError, match="wall_time_s"):
            incarnation_sequence_base(bad)
    with pytest.raises(ValueError, match="sequence_base"):
        RadioNetwork(["a", "b"], RadioConfig(), -5)
