"""declare_parameters on a real node, set through its SetParameters service as ``ros2 param set`` does."""
import re

import pytest

pytestmark = pytest.mark.ros


@pytest.fixture
def target(ros_node):
    """A node with a read-only, a ranged dynamic and a choice parameter; apply records its calls and
    refuses rate_hz 13 (a rule only the node knows)."""
    import rclpy

    from ctramp_common.live_parameters import declare_parameters
    from ctramp_common.parameters import ParamSpec

    node = rclpy.create_node("target", namespace="/robot1", context=ros_node.context)
    ros_node.executor.add_node(node)
    applied = []

    def apply(values, changed):
        if changed.get("rate_hz") == 13.0:
            raise ValueError("parameter 'rate_hz': 13 Hz beats with the LiDAR")
        applied.append(dict(changed))

    specs = [ParamSpec("robot_id", "robot1", "id"),
             ParamSpec("rate_hz", 2.0, "[Hz] publish rate", dynamic=True, gt=0.0, le=50.0),
             ParamSpec("confidence", 0.5, "[0..1]", dynamic=True, ge=0.0, le=1.0),
             ParamSpec("method", "a", "which", dynamic=True, choices=("a", "b"))]
    node.params = declare_parameters(node, specs, apply)
    node.applied = applied
    yield node
    ros_node.executor.remove_node(node)
    node.destroy_node()


def _set(ros_node, **values):
    from ctramp_common.parameter_client import set_parameters

    return set_parameters(ros_node.node, "/robot1/target", values, ros_node.spin_until)


def _get(ros_node, *names):
    from ctramp_common.parameter_client import get_parameters

    return get_parameters(ros_node.node, "/robot1/target", list(names), ros_node.spin_until)


def test_read_only_is_refused_and_described(ros_node, target):
    (result,) = _set(ros_node, robot_id="robot9")
    assert not result.successful and "read-only" in result.reason and "robot_id" in result.reason
    assert _get(ros_node, "robot_id") == {"robot_id": "robot1"}
    d = {x.name: x for x in target.describe_parameters(["robot_id", "rate_hz", "confidence", "method"])}
    assert d["robot_id"].read_only and not d["rate_hz"].read_only
    assert d["rate_hz"].additional_constraints == "in (0, 50]" and not d["rate_hz"].floating_point_range
    fp = d["confidence"].floating_point_range[0]
    assert (fp.from_value, fp.to_value) == (0.0, 1.0)
    assert d["method"].additional_constraints == "one of: a, b"


def test_bad_values_are_refused_by_name_and_the_old_value_stays(ros_node, target):
    for name, value, words in [("rate_hz", -5.0, "(0, 50]"), ("confidence", 1.5, "1.0"),
                               ("method", "nonsense", "one of: a, b"), ("rate_hz", "fast", "double")]:
        (result,) = _set(ros_node, **{name: value})
        assert not result.successful and name in result.reason and words in result.reason, result.reason
    (result,) = _set(ros_node, rate_hz=13.0)   # refused by the node's own rule
    assert not result.successful and result.reason == "parameter 'rate_hz': 13 Hz beats with the LiDAR"
    assert _get(ros_node, "rate_hz", "confidence", "method") == {"rate_hz": 2.0, "confidence": 0.5, "method": "a"}
    assert target.params.values == {"robot_id": "robot1", "rate_hz": 2.0, "confidence": 0.5, "method": "a"}
    assert target.applied == []


def test_good_values_are_applied_at_once(ros_node, target):
    results = _set(ros_node, rate_hz=10, method="b")   # an integer for a double is taken as 10.0
    assert all(r.successful for r in results), [r.reason for r in results]
    assert target.applied == [{"rate_hz": 10.0}, {"method": "b"}]
    assert target.params["rate_hz"] == 10.0 and isinstance(target.params["rate_hz"], float)
    got = _get(ros_node, "rate_hz", "method")
    assert got == {"rate_hz": 10.0, "method": "b"} and isinstance(got["rate_hz"], float)   # stored as a double


def test_a_bad_start_up_value_raises_naming_it(ros_node):
    import rclpy
    from rclpy.parameter import Parameter

    from ctramp_common.live_parameters import declare_parameters
    from ctramp_common.parameters import ParamSpec

    for spec, value, words in ((ParamSpec("rate_hz", 2.0, "", dynamic=True, gt=0.0), -1.0, "must be > 0, got -1.0"),
                               (ParamSpec("rate_hz", 2.0, "", ge=0.0, le=1.0), 1.5, "must be in [0, 1], got 1.5"),
                               (ParamSpec("rate_hz", 2.0, ""), "fast", "must be a double, got string 'fast'")):
        node = rclpy.create_node("bad_start", context=ros_node.context,
                                 parameter_overrides=[Parameter("rate_hz", value=value)])
        try:
            with pytest.raises(ValueError, match=re.escape(f"parameter 'rate_hz' {words}")):
                declare_parameters(node, [spec])
        finally:
            node.destroy_node()
