"""ctramp_common.node_help: which arguments ask for help, and what the help says (no rclpy)."""
from __future__ import annotations

import pytest

from ctramp_common import node_help
from ctramp_common.node_help import help_requested, node_help as help_text, parameter_lines, user_args


@pytest.mark.parametrize("argv,wanted", [
    (["ctramp-sim", "--help"], True),
    (["ctramp-sim", "-h"], True),
    (["ctramp-sim", "-h", "--ros-args", "-p", "seed:=1"], True),
    (["ctramp-sim"], False),
    (["ctramp-sim", "--ros-args", "-p", "robot_id:=-h"], False),        # a parameter's value
    (["ctramp-sim", "--ros-args", "--help"], False),                    # rcl's own arguments
    (["ctramp-sim", "--ros-args", "-p", "a:=1", "--", "--help"], True),  # `--` ends the ROS arguments
])
def test_help_is_asked_for_outside_the_ros_arguments_only(argv: list[str], wanted: bool) -> None:
    assert help_requested(argv) is wanted


def test_user_args_drops_every_ros_argument() -> None:
    argv = ["x", "--ros-args", "-r", "__ns:=/robot1", "--", "a", "--ros-args", "-p", "b:=1"]
    assert user_args(argv) == ["x", "a"]


NODE = {"class": "DemoNode", "node_name": "demo", "summary": "a demo node.",
        "parameters": [{"name": "rate_hz", "default": "2.0", "changes": "read-only", "allowed": "in [0.1, 100]",
                        "description": "[Hz] how often", "deprecated": True, "note": ""}],
        "endpoints": [{"kind": "publishes", "name": "map", "type": "nav_msgs/OccupancyGrid",
                       "qos": "reliable, transient_local, depth 1 (MAP_QOS)"},
                      {"kind": "service", "name": "publish_map", "type": "std_srvs/Trigger", "qos": "-"}]}


def test_help_lists_parameters_with_extras_and_endpoints_by_kind(monkeypatch) -> None:
    monkeypatch.setattr(node_help, "load_node_interface", lambda module: NODE)
    text = help_text("demo_pkg.demo_node", "ctramp-demo")
    assert text.startswith("usage: ctramp-demo [-h] [--ros-args")
    assert "ctramp-demo: a demo node." in text and "ctramp-demo --ros-args -r __ns:=/robot1" in text
    assert "  rate_hz (default 2.0; read-only; in [0.1, 100]; deprecated)\n      [Hz] how often" in text
    assert "publishes:\n  map  nav_msgs/OccupancyGrid  reliable, transient_local, depth 1 (MAP_QOS)" in text
    assert "services:\n  publish_map  std_srvs/Trigger\n" in text
    assert parameter_lines(NODE)[-1].startswith("  use_sim_time (default False")


def test_help_of_an_unrecorded_node_still_answers() -> None:
    text = help_text("ctramp_common.no_such_node", "ctramp-nothing")
    assert text.startswith("usage: ctramp-nothing") and "tools/gen_interfaces.py" in text
