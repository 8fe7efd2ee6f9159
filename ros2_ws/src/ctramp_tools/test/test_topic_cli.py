"""ctramp-topic: message formatting (no rclpy.init) and echo --once against a live publisher."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from ctramp_tools.topic_cli import build_parser, format_message


def test_format_message_truncates_long_arrays() -> None:
    from ctramp_msgs.msg import HeightMap

    hm = HeightMap(resolution=0.25, width=10, height=10)
    hm.data = np.arange(100, dtype=np.float32).tolist()
    hm.header.frame_id = "map"
    text = format_message(hm, max_array=4)
    assert "frame_id: 'map'" in text
    assert "width: 10" in text
    assert "data: [0, 1, 2, 3, ... (100 items)]" in text
    assert "variance: []" in text
    assert "  position:" in text  # nested message indented


def test_parser_requires_a_command() -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args([])
    opts = build_parser().parse_args(["echo", "/x", "--once", "--qos-durability", "transient_local"])
    assert opts.once and opts.qos_durability == "transient_local"


@pytest.mark.ros
def test_echo_once_receives_latched_map(ros_node, spawn) -> None:
    from ctramp_msgs.msg import HeightMap
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = ros_node.node.create_publisher(HeightMap, "/topic_cli_test/map", qos)
    hm = HeightMap(resolution=0.5, width=7, height=3)
    hm.data = np.full(21, 0.25, dtype=np.float32).tolist()
    pub.publish(hm)
    proc = spawn([sys.executable, "-m", "ctramp_tools.topic_cli", "echo", "/topic_cli_test/map",
                  "--once", "--qos-durability", "transient_local", "--timeout", "40"], name="echo")
    ros_node.spin_until(lambda: proc.poll() is not None, 60.0)
    log = Path(proc.log_path).read_text()
    assert proc.poll() == 0, log
    assert "width: 7" in log and "data: [0.25, 0.25" in log


@pytest.mark.ros
def test_hz_reports_the_publish_rate(ros_node, spawn) -> None:
    """ctramp-topic hz on a best-effort stream published at 20 Hz (wall timer) reports about 20."""
    import re

    from ctramp_common.qos import SENSOR_QOS
    from std_msgs.msg import String

    pub = ros_node.node.create_publisher(String, "/topic_cli_test/chatter", SENSOR_QOS)
    ros_node.node.create_timer(0.05, lambda: pub.publish(String(data="x")))
    proc = spawn([sys.executable, "-m", "ctramp_tools.topic_cli", "hz", "/topic_cli_test/chatter",
                  "--count", "30", "--timeout", "40"], name="hz")
    ros_node.spin_until(lambda: proc.poll() is not None, 60.0)
    log = Path(proc.log_path).read_text()
    assert proc.poll() == 0, log
    rates = [float(r) for r in re.findall(r"average rate: ([\d.]+)", log)]
    assert rates, log
    assert 10.0 < rates[-1] < 30.0, log     # 20 Hz; wide bounds: a shared CPU delays timers
