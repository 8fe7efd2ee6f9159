"""NodeHealth (ctramp_common.diagnostics): rates, ages, drop counts and levels, on made-up times."""
from __future__ import annotations

import pytest

from ctramp_common.diagnostics import ERROR, OK, WARN, NodeHealth, key_of, level_name


def values(health: NodeHealth, now_s: float) -> dict[str, str]:
    return dict(health.report(now_s).values)


def test_rate_over_the_window_and_age_of_the_newest() -> None:
    h = NodeHealth(window_s=5.0)
    h.add_input("points", warn_after_s=1.0, error_after_s=5.0)
    for k in range(100):                      # 10 Hz for 10 s, from t = 100 s
        h.received("points", 100.0 + 0.1 * k)
    assert h.rate_hz("points", 109.95) == pytest.approx(10.0, abs=0.3)
    assert h.age_s("points", 110.4) == pytest.approx(0.5)
    v = values(h, 110.4)
    assert float(v["points.rate_hz"]) == pytest.approx(9.0, abs=0.3)   # the last 0.5 s had none
    assert v["points.received"] == "100" and float(v["points.age_s"]) == pytest.approx(0.5)
    assert h.rate_hz("points", 200.0) == 0.0                          # nothing in the last window


def test_rate_right_after_the_start_counts_from_the_start() -> None:
    h = NodeHealth(window_s=10.0)
    h.add_input("odom", 1.0, 5.0)
    h.report(50.0)                            # the node's first reading of its clock
    for k in range(20):                       # 20 Hz for 1 s
        h.received("odom", 50.0 + 0.05 * (k + 1))
    assert h.rate_hz("odom", 51.0) == pytest.approx(20.0)


def test_levels_of_a_required_input_from_waiting_to_error() -> None:
    h = NodeHealth()
    h.add_input("odom", warn_after_s=1.0, error_after_s=5.0)
    r = h.report(10.0)
    assert (r.level, r.message) == (WARN, "waiting for odom")
    assert dict(r.values)["odom.age_s"] == "never"
    r = h.report(15.5)
    assert r.level == ERROR and "no odom" in r.message
    h.received("odom", 16.0)
    assert h.report(16.5).level == OK and h.report(16.5).message == "OK"
    assert h.report(17.5).level == WARN and "odom late" in h.report(17.5).message
    assert h.report(21.5).level == ERROR and "odom stopped" in h.report(21.5).message


def test_optional_inputs_and_counts_never_raise_the_level() -> None:
    h = NodeHealth()
    h.add_input("peer_trajectories", 1.0, 2.0, required=False)
    h.counted("points.no_return", 7082)
    h.counted("points.no_return", 18)
    h.counted("clouds.empty")
    r = h.report(100.0)
    assert r.level == OK
    v = dict(r.values)
    assert v["points.no_return"] == "7100" and v["clouds.empty"] == "1"
    assert v["peer_trajectories.age_s"] == "never"


def test_a_recent_drop_warns_and_an_old_one_stays_counted() -> None:
    h = NodeHealth(window_s=5.0)
    h.dropped("cloud frame", 10.0)
    h.dropped("cloud frame", 11.0)
    r = h.report(12.0)
    assert r.level == WARN and "dropped cloud frame (2 so far)" in r.message
    assert dict(r.values)["dropped.cloud_frame"] == "2"
    r = h.report(20.0)
    assert r.level == OK and dict(r.values)["dropped.cloud_frame"] == "2"


def test_set_values_and_their_levels_join_the_worst_first_message() -> None:
    h = NodeHealth()
    h.set("checkpoint", "write failed", level=WARN, message="checkpoint: cannot write /x")
    h.set("prediction.latency_ms", 12.5)
    h.add_input("points", 1.0, 2.0)
    h.received("points", 1.0)
    r = h.report(10.0)
    assert r.level == ERROR
    assert r.message.startswith("points stopped") and r.message.endswith("checkpoint: cannot write /x")
    assert dict(r.values)["prediction.latency_ms"] == "12.5"


def test_clock_not_started_and_clock_that_went_back() -> None:
    h = NodeHealth()
    h.add_input("points", 1.0, 5.0)
    h.received("points", 0.0)                 # use_sim_time before /clock: counted, no time
    r = h.report(0.0)
    assert (r.level, r.message) == (WARN, "waiting for the clock")
    assert dict(r.values)["points.received"] == "1"
    h.received("points", 100.0)
    assert h.report(100.5).level == OK
    h.report(3.0)                              # a new sim run: the windows start again
    assert h.age_s("points", 3.0) is None and h.report(3.5).message == "waiting for points"
    assert dict(h.report(3.5).values)["points.received"] == "2"


def test_names_and_thresholds() -> None:
    assert key_of("Cloud frame!") == "cloud_frame" and key_of("  ") == "unnamed"
    assert [level_name(k) for k in range(4)] == ["OK", "WARN", "ERROR", "STALE"]
    with pytest.raises(ValueError, match="warn_after_s"):
        NodeHealth().add_input("x", 5.0, 1.0)
    with pytest.raises(ValueError, match="window_s"):
        NodeHealth(window_s=0.0)
