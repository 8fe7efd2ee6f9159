"""Every parameter of every node is read-only or dynamic, through the SetParameters service as
``ros2 param set`` uses it: a read-only one is refused; a dynamic one refuses a value outside its
range (and keeps its value) and takes a good one, which its node applies without error."""
from __future__ import annotations

import importlib

import pytest

pytestmark = pytest.mark.ros

NODES = [  # module, class, parameter overrides that make it start quickly in-process
    ("ctramp_sim.sim_node", "SimNode", {"cells": 64, "size_m": 15.0, "real_time_factor": 0.0}),
    ("ctramp_mapping.mapping_node", "MappingNode", {}),
    ("ctramp_navigation.navigator_node", "NavigatorNode", {}),
    ("ctramp_relay.relay_node", "RelayNode", {}),
    ("ctramp_inference.inference_node", "InferenceNode", {}),
    ("ctramp_viewer.viewer_node", "ViewerNode", {}),
]


def _bad_value(spec):
    """A value just outside the spec's range (None when every value of its type is allowed)."""
    step = 1 if spec.kind == "int" else 0.5
    if spec.ge is not None:
        return spec.ge - step
    if spec.gt is not None or spec.lt is not None:
        return spec.gt if spec.gt is not None else spec.lt
    if spec.le is not None:
        return spec.le + step
    if spec.choices:
        return "not-a-choice"
    return None


@pytest.mark.parametrize("module, cls_name, overrides", NODES, ids=[n[1] for n in NODES])
def test_every_parameter_is_read_only_or_checked_live(ros_node, tiny_models, module, cls_name, overrides):
    from rclpy.parameter import Parameter

    from ctramp_common.parameter_client import get_parameters, set_parameters

    if cls_name == "InferenceNode":
        overrides = {"model_dir": str(tiny_models)}
    cls = getattr(importlib.import_module(module), cls_name)
    node = cls(namespace="/robot1", context=ros_node.context,
               parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
    ros_node.executor.add_node(node)
    target = f"/robot1/{node.get_name()}"
    try:
        specs = node.params.specs
        declared = set(node._parameters) - {"use_sim_time", "start_type_description_service"}
        assert declared == set(specs), f"declared without a spec: {sorted(declared - set(specs))}"
        for d in node.describe_parameters(sorted(specs)):
            assert d.read_only != specs[d.name].dynamic, d.name
        before = node.params.values.copy()
        for name, spec in specs.items():
            value = before[name] if before[name] is not None else [1.0]
            (result,) = set_parameters(ros_node.node, target, {name: value}, ros_node.spin_until)
            if not spec.dynamic:
                assert not result.successful and "read-only" in result.reason, (name, result.reason)
                continue
            assert result.successful, (name, result.reason)   # the same value again: applied cleanly
            bad = _bad_value(spec)
            if bad is not None:
                (result,) = set_parameters(ros_node.node, target, {name: bad}, ros_node.spin_until)
                assert not result.successful and name in result.reason, (name, bad, result.reason)
        given = sorted(k for k, v in before.items() if v is not None)   # an unset one fails the whole get
        assert get_parameters(ros_node.node, target, given, ros_node.spin_until) == {k: before[k] for k in given}
    finally:
        ros_node.executor.remove_node(node)
        node.destroy_node()
