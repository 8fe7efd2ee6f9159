"""Declare a node's ParamSpecs and keep them live: ``ros2 param set`` is checked, applied, or refused.

    self.params = declare_parameters(self, SPECS, apply=self._apply_parameters)
    self.params["min_period_s"]          # the current value, as the node uses it

Each spec becomes a parameter with a ParameterDescriptor: its description, ``read_only`` unless
the spec is dynamic, a floating_point_range / integer_range where the spec has two closed
bounds, and the allowed values in words in ``additional_constraints`` (``ros2 param describe``
shows all of them). Start-up values are checked first (ValueError naming the parameter: exit
code 2 through run_node).

One on-set callback checks every later set: rclpy itself refuses a read-only parameter; a wrong
type, a value out of range or not among the choices is refused here with a reason naming the
parameter and what it must be. A good value goes to the node's ``apply(values, changed)`` hook
with every current value (the changed ones replaced); the hook makes the change take effect at
once or raises one of ``errors`` (ValueError by default), whose text becomes the refusal reason.
Refused values are never stored: the node keeps its old value.

Parameters are declared with dynamic typing so that the type check is ours and its reason names
the parameter (rclpy's own names only the types), and so that an integer is accepted for a
double (``-p min_period_s:=1``); the node always sees a float, and a value set later is stored
as a double (a pre-set callback converts it, so no other pre-set callback may be added). Typed parameters without a
default (``default=None``) are declared by type and keep rclpy's type check.
"""
from __future__ import annotations

from typing import Any, Callable, Iterable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ctramp_common.parameters import ParamSpec, start_values

ApplyHook = Callable[[dict[str, Any], dict[str, Any]], None]
_UNSET_TYPES = {"float[]": Parameter.Type.DOUBLE_ARRAY, "int[]": Parameter.Type.INTEGER_ARRAY,
                "str[]": Parameter.Type.STRING_ARRAY, "float": Parameter.Type.DOUBLE,
                "int": Parameter.Type.INTEGER, "str": Parameter.Type.STRING, "bool": Parameter.Type.BOOL}


def descriptor(spec: ParamSpec, ranged: bool = True) -> ParameterDescriptor:
    """The ParameterDescriptor ``ros2 param describe`` shows for spec (without its range: not ranged)."""
    d = ParameterDescriptor(description=spec.description, read_only=not spec.dynamic,
                            additional_constraints=spec.constraints(), dynamic_typing=spec.default is not None)
    bounds = spec.bounds if ranged else None
    if bounds is not None and spec.kind == "float":
        d.floating_point_range = [FloatingPointRange(from_value=float(bounds[0]), to_value=float(bounds[1]), step=0.0)]
    elif bounds is not None and spec.kind == "int":
        d.integer_range = [IntegerRange(from_value=int(bounds[0]), to_value=int(bounds[1]), step=1)]
    return d


class LiveParameters:
    """The current values of a node's declared specs, kept up to date on every accepted set."""

    def __init__(self, specs: Iterable[ParamSpec], values: dict[str, Any], apply: ApplyHook | None,
                 errors: tuple[type[BaseException], ...]) -> None:
        self.specs = {s.name: s for s in specs}
        self.values = values
        self.apply = apply
        self.errors = errors
        self.refused = 0

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def pre_set(self, parameters: list[Parameter]) -> list[Parameter]:
        """rclpy's pre-set callback: an integer given for a double is stored as a double."""
        out = []
        for param in parameters:
            spec = self.specs.get(param.name)
            if spec is not None and spec.kind == "float" and param.type_ == Parameter.Type.INTEGER:
                param = Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
            elif spec is not None and spec.kind == "float[]" and param.type_ == Parameter.Type.INTEGER_ARRAY:
                param = Parameter(param.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in param.value])
            out.append(param)
        return out

    def on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        """rclpy's on-set callback: check, apply, then store (or refuse and store nothing)."""
        changed: dict[str, Any] = {}
        for param in parameters:
            spec = self.specs.get(param.name)
            if spec is None:
                continue   # use_sim_time and parameters declared elsewhere are checked elsewhere
            if not spec.dynamic:   # rclpy refuses read-only parameters before this callback
                return self._refuse(f"parameter {spec.name} is read-only: set it at start-up")
            if param.type_ == Parameter.Type.NOT_SET:
                return self._refuse(f"parameter {spec.name} cannot be unset")
            why = spec.problem(param.value)
            if why:
                return self._refuse(why)
            changed[spec.name] = spec.coerce(param.value)
        if not changed:
            return SetParametersResult(successful=True)
        candidate = {**self.values, **changed}
        if self.apply is not None:
            try:
                self.apply(candidate, changed)
            except self.errors as exc:
                return self._refuse(str(exc) or type(exc).__name__)
        self.values.update(changed)
        return SetParametersResult(successful=True)

    def _refuse(self, reason: str) -> SetParametersResult:
        self.refused += 1
        return SetParametersResult(successful=False, reason=reason)


def declare_parameters(node: Node, specs: Iterable[ParamSpec], apply: ApplyHook | None = None,
                       errors: tuple[type[BaseException], ...] = (ValueError,)) -> LiveParameters:
    """Declare specs on node, check the start-up values, register the on-set callback.

    ValueError naming the parameter when a start-up value is refused."""
    specs = list(specs)
    given = {}
    for spec in specs:
        value = spec.default if spec.default is not None else _UNSET_TYPES[spec.kind]
        try:
            node.declare_parameter(spec.name, value, descriptor(spec))
        except InvalidParameterValueException:   # outside its range: refused below, in the words of the spec
            node.declare_parameter(spec.name, value, descriptor(spec, ranged=False))
        given[spec.name] = node.get_parameter_or(spec.name, Parameter(spec.name, value=None)).value
    live = LiveParameters(specs, start_values(specs, given), apply, errors)
    node.add_pre_set_parameters_callback(live.pre_set)
    node.add_on_set_parameters_callback(live.on_set)
    return live
