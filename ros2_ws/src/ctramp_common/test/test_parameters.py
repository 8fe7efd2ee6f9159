"""ParamSpec rules without rclpy: types, ranges, choices, sentinels, start-up values, tables."""
import array
import enum

import pytest

from ctramp_common.parameters import ParamSpec, kind_of, specs_from_table, start_values


def test_kinds_follow_the_default():
    assert [kind_of(v) for v in (True, 3, 0.5, "x", [1.0], [1], ["a"], [])] == \
        ["bool", "int", "float", "str", "float[]", "int[]", "str[]", "float[]"]

    class Type(enum.Enum):   # stands in for rclpy's Parameter.Type
        STRING_ARRAY = 9

    assert kind_of(Type.STRING_ARRAY) == "str[]"
    with pytest.raises(ValueError, match="kind"):
        kind_of(object())


def test_range_refusals_name_the_parameter_and_the_range():
    spec = ParamSpec("min_period_s", 0.25, "[s]", dynamic=True, ge=0.0)
    assert spec.problem(0.0) == "" and spec.problem(3) == ""
    assert spec.problem(-5.0) == "parameter 'min_period_s' must be >= 0, got -5.0"
    conf = ParamSpec("working_min_confidence", 0.5, "", ge=0.0, le=1.0)
    assert conf.problem(1.5) == "parameter 'working_min_confidence' must be in [0, 1], got 1.5"
    assert conf.bounds == (0.0, 1.0)
    rate = ParamSpec("tick_rate_hz", 5.0, "", gt=0.0, le=100.0)
    assert rate.problem(0.0) == "parameter 'tick_rate_hz' must be in (0, 100], got 0.0" and rate.bounds is None
    assert ParamSpec("x", 1.0, "", lt=2.0).constraints() == "< 2"
    assert ParamSpec("x", 1.0, "").constraints() == ""


def test_sentinels_choices_and_extra_rules():
    rt = ParamSpec("region_threshold", -1.0, "", ge=0.0, le=1.0, special=(-1.0,))
    assert rt.problem(-1.0) == "" and rt.problem(0.3) == "" and rt.bounds is None
    assert rt.problem(-0.5) == "parameter 'region_threshold' must be -1 or in [0, 1], got -0.5"
    method = ParamSpec("method", "vae", "", choices=("vae", "vae_cl"))
    assert method.problem("nonsense") == "parameter 'method' must be one of: vae, vae_cl; got 'nonsense'"
    even = ParamSpec("pairs", [], "", check=lambda v: "needs start/end pairs" if len(v) % 2 else "")
    assert even.problem([0.1, 0.2]) == "" and even.problem([0.5]) == "parameter 'pairs': needs start/end pairs"


def test_wrong_types_are_refused_by_name_and_ints_pass_for_doubles():
    spec = ParamSpec("comm_range_m", 10.0, "", gt=0.0)
    assert spec.problem("far") == "parameter 'comm_range_m' must be a double, got string 'far'"
    assert spec.problem(True) == "parameter 'comm_range_m' must be a double, got bool True"
    assert spec.problem(float("nan")) == "parameter 'comm_range_m' must be a finite number, got nan"
    assert spec.coerce(12) == 12.0 and isinstance(spec.coerce(12), float)
    count = ParamSpec("min_peer_points", 5, "", ge=1)
    assert count.problem(2.5) == "parameter 'min_peer_points' must be an integer, got double 2.5"
    wp = ParamSpec("waypoints", [], "")
    assert wp.problem([1, 2.5]) == "" and wp.coerce(array.array("d", [1.0, 2.0])) == [1.0, 2.0]
    assert wp.problem("1,2") == "parameter 'waypoints' must be a double array, got string '1,2'"
    ids = ParamSpec("robot_ids", None, "", kind="str[]")
    assert ids.problem(["robot1"]) == "" and "must be set" in ids.problem(None)


def test_start_values_check_everything_and_keep_unset_ones():
    specs = [ParamSpec("a", 1.0, "", ge=0.0), ParamSpec("b", None, "", kind="float[]")]
    assert start_values(specs, {"a": 2, "b": None}) == {"a": 2.0, "b": None}
    with pytest.raises(ValueError, match="parameter 'a' must be >= 0, got -1"):
        start_values(specs, {"a": -1, "b": None})


def test_tables_get_rules_and_a_stale_rule_is_an_error():
    table = {"rate_hz": (2.0, "[Hz]"), "robot_id": ("robot1", "id")}
    specs = specs_from_table(table, {"rate_hz": {"dynamic": True, "gt": 0.0}})
    assert [(s.name, s.dynamic, s.constraints()) for s in specs] == [("rate_hz", True, "> 0"),
                                                                      ("robot_id", False, "")]
    with pytest.raises(ValueError, match="renamed_hz"):
        specs_from_table(table, {"renamed_hz": {"dynamic": True}})
