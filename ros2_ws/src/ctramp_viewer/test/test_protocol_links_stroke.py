"""Client messages, the rate-limited log, relay link statuses, node levels and stroke checks."""
from __future__ import annotations

import json

import numpy as np
import pytest

from ctramp_viewer.protocol import (MAX_CLIENT_MESSAGE_BYTES, Ping, ProtocolError, RateLimitedLog, Select,
                                    parse_client_message)
from ctramp_viewer.node_health import MAX_ENTRIES, STALE_AFTER_S, NodeLevels, level_of
from ctramp_viewer.relay_links import link_from_status, links_from_statuses
from ctramp_viewer.stroke import StrokeError, validate_stroke

ROBOTS, LAYERS = {"robot1"}, ("working", "obstacles")


def test_good_messages() -> None:
    assert parse_client_message(json.dumps({"type": "select", "robot": "robot1", "layer": "obstacles"}),
                                ROBOTS, LAYERS) == Select("robot1", "obstacles")
    assert parse_client_message('{"type": "ping", "t": 3}', ROBOTS, LAYERS) == Ping(3.0)


@pytest.mark.parametrize("raw", [
    "{", "[]", "null", '{"type": "nope"}', '{"type": "select", "robot": "robot9", "layer": "working"}',
    '{"type": "select", "robot": "robot1", "layer": "lidar"}', '{"type": "select", "robot": 1, "layer": []}',
    '{"type": "ping", "t": "x"}', '{"type": "ping", "t": true}', '{"type": "ping", "t": NaN}', b"\x00\x01",
    json.dumps({"type": "ping", "pad": "x" * MAX_CLIENT_MESSAGE_BYTES}),
])
def test_malformed_messages_raise_protocol_error(raw) -> None:
    with pytest.raises(ProtocolError):
        parse_client_message(raw, ROBOTS, LAYERS)


def test_rate_limited_log_reports_what_it_held_back() -> None:
    now = [0.0]
    lines: list[str] = []
    log = RateLimitedLog(lines.append, period_s=5.0, clock=lambda: now[0])
    assert log("a") and not log("b") and not log("c")
    now[0] = 6.0
    assert log("d")
    assert lines == ["a", "d (2 more since the last report)"] and log.total == 4


def test_link_statuses() -> None:
    link = link_from_status("robot1->robot2", {"in_range": "True", "distance_m": "4.5",
                                               "bytes_sent_estimated": "1200", "bytes_delivered_serialized": "900",
                                               "messages_delivered": "3"})
    assert link.in_range and link.distance_m == 4.5 and link.bytes_sent == 1200 and link.bytes_delivered == 900
    odd = link_from_status("a->b", {"in_range": "False", "distance_m": "nan", "bytes_sent_estimated": "lots"})
    assert not odd.in_range and odd.distance_m is None and odd.bytes_sent is None
    assert link_from_status("sim", {}) is None
    assert [(l.src, l.dst) for l in links_from_statuses([("b->a", {}), ("x", {}), ("a->b", {})])] == [
        ("a", "b"), ("b", "a")]


def test_node_levels_change_go_stale_and_stay_bounded() -> None:
    levels = NodeLevels()
    assert levels.update("/robot1/elevation_mapping: mapping", "robot1", 0, "OK", wall_s=10.0)   # new node
    assert not levels.update("/robot1/elevation_mapping: mapping", "robot1", 0, "OK", wall_s=11.0)
    assert levels.update("/robot1/elevation_mapping: mapping", "robot1", 1, "points late", wall_s=12.0)
    levels.update("/relay: relay", "relay", 0, "OK", wall_s=12.0)
    shown = levels.to_json(wall_s=13.0)
    assert [(n["hardware_id"], n["level"], n["message"]) for n in shown] == [("relay", "OK", "OK"),
                                                                              ("robot1", "WARN", "points late")]
    assert {n["level"] for n in levels.to_json(wall_s=12.0 + STALE_AFTER_S + 0.1)} == {"STALE"}
    assert level_of(b"\x02") == 2 and level_of(b"\x07") == 2 and level_of(1) == 1   # unknown: ERROR
    for k in range(MAX_ENTRIES + 10):
        levels.update(f"/n{k}: x", "flood", 0, "OK", wall_s=20.0)
    assert len(levels.to_json(wall_s=20.0)) == MAX_ENTRIES


def test_stroke_checks_have_clear_messages() -> None:
    assert validate_stroke([[0, 0], [30, 30]], 30.0).shape == (2, 2)
    for points, text in (([], "at least 2"), ([[1, 1]], "at least 2"), ([[1, 1], [31, 1]], "leaves the 30 m x 30 m"),
                         ([[1, 1], [-0.5, 2]], "1 of 2 points outside"), ("x", "list"),
                         ([[1, 1], [1]], "pair"), ([[1, 1], [np.nan, 1]], "finite"), ([[1, "a"], [1, 2]], "pair")):
        with pytest.raises(StrokeError, match=text):
            validate_stroke(points, 30.0)
