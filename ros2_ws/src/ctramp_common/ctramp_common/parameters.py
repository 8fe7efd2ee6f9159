"""Node parameters as specs: type, range or choices, and whether they may change while running.

Plain Python (no rclpy), so every rule is tested without ``rclpy.init``. The ROS side,
ctramp_common.live_parameters, declares the specs on a node (read-only ones with
``read_only=True``, so ``ros2 param set`` is refused) and checks every set against them.

A spec is either dynamic (checked on set, then applied by the node at once) or read-only
(fixed at start-up). Nodes keep their tables as ``name -> (default, description)`` and say in
a separate rules table what is dynamic and which values are allowed (``specs_from_table``),
so a parameter added to a table without a rule is read-only.

Every problem is reported as a sentence that names the parameter and what it must be, e.g.
``parameter 'min_period_s' must be >= 0, got -5.0``.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

KINDS = ("bool", "int", "float", "str", "float[]", "int[]", "str[]")
_KIND_WORDS = {"bool": "a bool", "int": "an integer", "float": "a double", "str": "a string",
               "float[]": "a double array", "int[]": "an integer array", "str[]": "a string array"}
# rclpy's Parameter.Type members that declare a typed parameter without a default
_TYPE_KINDS = {"DOUBLE_ARRAY": "float[]", "INTEGER_ARRAY": "int[]", "STRING_ARRAY": "str[]",
               "DOUBLE": "float", "INTEGER": "int", "STRING": "str", "BOOL": "bool"}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter. ``default`` None: typed by ``kind``, unset until given.

    Bounds (``ge``/``gt``/``le``/``lt``) apply to numbers; ``special`` are values allowed outside
    them (sentinels such as -1 = "the model's own"); ``choices`` lists every allowed value;
    ``check`` is any further rule, returning what is wrong ("" when the value is fine).
    """
    name: str
    default: Any
    description: str
    dynamic: bool = False
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    choices: tuple = ()
    special: tuple = ()
    check: Callable[[Any], str] | None = None
    kind: str = ""

    def __post_init__(self) -> None:
        if not self.kind:
            object.__setattr__(self, "kind", kind_of(self.default))
        if self.kind not in KINDS:
            raise ValueError(f"parameter '{self.name}': unknown kind {self.kind!r}")

    @property
    def bounds(self) -> tuple[float, float] | None:
        """(low, high) when both ends are closed: what a ROS floating_point/integer range can say."""
        if self.ge is None or self.le is None or self.special or self.gt is not None or self.lt is not None:
            return None
        return self.ge, self.le

    def constraints(self) -> str:
        """What the value must be, in words: 'in [0, 1]', '> 0', 'one of: a, b', '' for anything."""
        if self.choices:
            return "one of: " + ", ".join(str(c) for c in self.choices)
        low = (f"[{_num(self.ge)}" if self.ge is not None else f"({_num(self.gt)}"
               if self.gt is not None else None)
        high = (f"{_num(self.le)}]" if self.le is not None else f"{_num(self.lt)})"
                if self.lt is not None else None)
        if low and high:
            text = f"in {low}, {high}"
        elif low:
            text = (">= " if low[0] == "[" else "> ") + low[1:]
        elif high:
            text = ("<= " if high[-1] == "]" else "< ") + high[:-1]
        else:
            text = ""
        if text and self.special:
            text = " or ".join(_num(s) for s in self.special) + " or " + text
        return text

    def problem(self, value: Any) -> str:
        """Why value is refused ('' when it is fine): wrong type, out of range, not a choice."""
        if value is None:
            return f"parameter '{self.name}' must be set to {_KIND_WORDS[self.kind]}"
        if not _has_kind(self.kind, value):
            return (f"parameter '{self.name}' must be {_KIND_WORDS[self.kind]}, "
                    f"got {_kind_word(value)} {_show(value)}")
        value = self.coerce(value)
        if self.kind == "float" and not math.isfinite(value):
            return f"parameter '{self.name}' must be a finite number, got {_show(value)}"
        if self.choices and value not in self.choices:
            return f"parameter '{self.name}' must be {self.constraints()}; got {_show(value)}"
        if self.kind in ("int", "float") and value not in self.special and not self._in_range(value):
            return f"parameter '{self.name}' must be {self.constraints()}, got {_show(value)}"
        if self.check is not None:
            why = self.check(value)
            if why:
                return f"parameter '{self.name}': {why}"
        return ""

    def coerce(self, value: Any) -> Any:
        """The value as the node uses it: an int given for a double becomes a float, arrays lists."""
        if value is None:
            return None
        if self.kind == "float":
            return float(value)
        if self.kind == "float[]":
            return [float(v) for v in value]
        if self.kind.endswith("[]"):
            return list(value)
        return value

    def _in_range(self, v: float) -> bool:
        return ((self.ge is None or v >= self.ge) and (self.gt is None or v > self.gt)
                and (self.le is None or v <= self.le) and (self.lt is None or v < self.lt))


def kind_of(default: Any) -> str:
    """The kind a default implies; an rclpy Parameter.Type member gives a typed, unset parameter."""
    if isinstance(default, enum.Enum) and default.name in _TYPE_KINDS:
        return _TYPE_KINDS[default.name]
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "int"
    if isinstance(default, float):
        return "float"
    if isinstance(default, str):
        return "str"
    if isinstance(default, (list, tuple)):
        if default and all(isinstance(v, str) for v in default):
            return "str[]"
        if default and all(isinstance(v, int) and not isinstance(v, bool) for v in default):
            return "int[]"
        return "float[]"   # also an empty list: a list of numbers (ints allowed)
    raise ValueError(f"no parameter kind for default {default!r}; give kind=")


def specs_from_table(table: Mapping[str, tuple[Any, str]], rules: Mapping[str, Mapping[str, Any]]
                     ) -> list[ParamSpec]:
    """ParamSpecs from a ``name -> (default, description)`` table and ``name -> ParamSpec fields``
    rules (``{"comm_range_m": {"dynamic": True, "gt": 0.0}}``). A rule for a name the table lacks
    is an error (a renamed parameter must not silently lose its rule)."""
    stale = set(rules) - set(table)
    if stale:
        raise ValueError(f"rules for undeclared parameter(s): {', '.join(sorted(stale))}")
    specs = []
    for name, (default, description) in table.items():
        if isinstance(default, enum.Enum):   # typed, no default (rclpy's Parameter.Type)
            specs.append(ParamSpec(name, None, description, **{"kind": kind_of(default), **rules.get(name, {})}))
        else:
            specs.append(ParamSpec(name, default, description, **rules.get(name, {})))
    return specs


def start_values(specs: Iterable[ParamSpec], given: Mapping[str, Any]) -> dict[str, Any]:
    """Check the values a node started with; the coerced values, or ValueError naming the first bad
    one (run_node turns it into exit code 2). A spec whose default is None may stay unset."""
    out = {}
    for spec in specs:
        value = given.get(spec.name)
        if value is None and spec.default is None:
            out[spec.name] = None
            continue
        why = spec.problem(value)
        if why:
            raise ValueError(why)
        out[spec.name] = spec.coerce(value)
    return out


def _has_kind(kind: str, value: Any) -> bool:
    if kind == "bool":
        return isinstance(value, bool)
    if kind == "int":
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == "float":
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind == "str":
        return isinstance(value, str)
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) and not hasattr(value, "typecode"):
        return False
    item = {"float[]": "float", "int[]": "int", "str[]": "str"}[kind]
    return all(_has_kind(item, v) for v in value)


def _kind_word(value: Any) -> str:
    for kind in ("bool", "int", "float", "str"):
        if _has_kind(kind, value):
            return _KIND_WORDS[kind][_KIND_WORDS[kind].index(" ") + 1:]
    return "an array" if isinstance(value, (list, tuple)) or hasattr(value, "typecode") else type(value).__name__


def _show(value: Any) -> str:
    if hasattr(value, "typecode"):   # array.array from a parameter message
        value = list(value)
    return repr(value)


def _num(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)
