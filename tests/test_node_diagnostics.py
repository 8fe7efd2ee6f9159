"""Every node of the stack publishes its health on /diagnostics: one status named
"<node>: <what>" with hardware_id = its robot (or the global node's name) and the figures the
interface documents (docs/interfaces.md "Diagnostics"). All nodes in this process, default
parameters (the sim: one robot, so its /clock also drives nothing here)."""
from __future__ import annotations

from pathlib import Path

import pytest

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parent.parent


def _nodes(context, tmp_path: Path) -> list[tuple[object, str, str, set[str]]]:
    """(node, status name, hardware_id, keys it must report) for each node of the stack."""
    from rclpy.parameter import Parameter

    from ctramp_common.bag_types import ctramp_typestore
    from ctramp_inference.inference_node import InferenceNode
    from ctramp_mapping.mapping_node import MappingNode
    from ctramp_navigation.navigator_node import NavigatorNode
    from ctramp_relay.relay_node import RelayNode
    from ctramp_sim.sim_node import SimNode
    from ctramp_tools.bag_sequence import BagSequence, SplitConfig
    from ctramp_tools.recorder import BagRecorder
    from ctramp_viewer.state import ViewerState
    from ctramp_viewer.viewer_node import ViewerNode

    models = Parameter("model_dir", Parameter.Type.STRING, str(ROOT / "models"))
    bags = BagSequence(tmp_path / "bag", ctramp_typestore(), SplitConfig(0, 0.0))
    return [
        (SimNode(context=context), "/ctramp_sim: sim", "sim",
         {"sim_time_s", "real_time_factor_target", "sim_time_given_up_s", "/robot1/cmd_vel.rate_hz"}),
        (MappingNode(context=context, namespace="robot1"), "/robot1/elevation_mapping: mapping", "robot1",
         {"points.rate_hz", "points.age_s", "odom.rate_hz", "odom.age_s", "points.no_return", "points.outside_map",
          "clouds.empty", "checkpoint", "map.scans_fused"}),
        (NavigatorNode(context=context, namespace="robot1"), "/robot1/navigator: navigation", "robot1",
         {"odom.rate_hz", "odom.age_s", "obstacles.age_s", "goal.state", "checkpoint"}),
        (InferenceNode(context=context, namespace="robot1", parameter_overrides=[models]),
         "/robot1/inference: inference", "robot1",
         {"elevation_map.rate_hz", "elevation_map.age_s", "peer_trajectories.age_s", "predictions"}),
        (RelayNode(context=context), "/relay: relay", "relay", {"links", "links_in_range"}),
        (ViewerNode(ViewerState(), context=context), "/viewer: viewer", "viewer", {"robots", "nodes_heard"}),
        (BagRecorder(bags, ["/robot1/odom"], False, None, None, 1.0, 0.0, context=context),
         "/ctramp_recorder: recorder", "recorder", {"messages.received", "topics", "bags"}),
    ]


def test_every_node_publishes_its_health_on_diagnostics(ros_node, tmp_path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from ctramp_common.qos import DIAGNOSTICS_QOS

    heard: dict[str, object] = {}
    ros_node.node.create_subscription(DiagnosticArray, "/diagnostics",
                                      lambda m: heard.update({s.name: s for s in m.status}), DIAGNOSTICS_QOS)
    nodes = []
    try:
        for entry in _nodes(ros_node.context, tmp_path):
            nodes.append(entry)
            ros_node.executor.add_node(entry[0])
        names = {name for _, name, _, _ in nodes}
        assert ros_node.spin_until(lambda: names <= set(heard), 20.0), sorted(set(heard))
        for _, name, hardware_id, keys in nodes:
            status = heard[name]
            assert status.hardware_id == hardware_id, (name, status.hardware_id)
            assert status.level in (b"\x00", b"\x01", b"\x02") and status.message, (name, status)
            got = {kv.key for kv in status.values}
            assert keys <= got, (name, sorted(keys - got))
    finally:
        for node, *_ in nodes:
            ros_node.executor.remove_node(node)
            node.destroy_node()
