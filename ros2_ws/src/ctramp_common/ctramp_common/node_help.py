"""`--help` for node executables, answered from the package's generated interface.json.

A node's parameters and endpoints are recorded by tools/gen_interfaces.py, which constructs each
node in-process, into ``<package>/interface.json`` (the same records as docs/interfaces.md and
the package README; ``--check`` fails when any of them is stale). Help is printed from that
file, so it needs neither the node's construction nor torch or pybullet, and cannot disagree
with the documentation. ``ctramp_common.node_runtime.run_node`` calls ``help_requested`` before
``rclpy.init``; everything after ``--ros-args`` (up to a closing ``--``) belongs to ROS, so
``-p name:=-h`` is a parameter value, not a request for help. No rclpy import here.
"""
from __future__ import annotations

import json
import sys
import textwrap
from importlib import resources

INTERFACE_FILE = "interface.json"
ROS_ARGUMENTS = """\
ROS arguments (everything after --ros-args goes to rclpy unchanged):
  -r __ns:=/robot1            run in a namespace (per-robot nodes run in /robotN)
  -r __node:=NAME             rename the node
  -r FROM:=TO                 remap a topic or service name
  -p NAME:=VALUE              set a parameter (a YAML value: 2, 0.5, true, "[robot1, robot2]")
  --params-file FILE.yaml     set parameters from a ROS 2 parameter file
  --log-level LEVEL           debug, info, warn, error or fatal
  e.g. {prog} --ros-args -r __ns:=/robot1 -p use_sim_time:=true"""


def user_args(argv: list[str]) -> list[str]:
    """The arguments of argv that are not ROS arguments (outside ``--ros-args ... [--]``)."""
    out, in_ros = [], False
    for arg in argv:
        if arg == "--ros-args":
            in_ros = True
        elif in_ros and arg == "--":
            in_ros = False
        elif not in_ros:
            out.append(arg)
    return out


def help_requested(argv: list[str] | None = None) -> bool:
    """True when -h or --help is among the non-ROS arguments (argv: as rclpy takes it; None: sys.argv)."""
    args = user_args(sys.argv[1:] if argv is None else list(argv))
    return "-h" in args or "--help" in args


def load_node_interface(module: str) -> dict | None:
    """The recorded interface of the node defined in ``module`` (e.g. ``ctramp_sim.sim_node``);
    None when its package has no interface.json or the file does not list the module."""
    package = module.split(".")[0]
    try:
        text = resources.files(package).joinpath(INTERFACE_FILE).read_text()
    except (ModuleNotFoundError, FileNotFoundError, NotADirectoryError):
        return None
    return json.loads(text).get("nodes", {}).get(module)


def _wrapped(text: str, indent: str = "      ") -> list[str]:
    return textwrap.wrap(text, width=100, initial_indent=indent, subsequent_indent=indent) or []


def parameter_lines(node: dict) -> list[str]:
    """``parameters:`` with each one's default, its recorded extras (e.g. ``live`` or
    ``read-only``, ``in [0, 100]``: words that say themselves; a true flag by its name) and its
    description."""
    lines = ["parameters (-p NAME:=VALUE):"]
    for param in node.get("parameters", []):
        extras = [k.replace("_", " ") if v is True else str(v) for k, v in param.items()
                  if k not in ("name", "default", "description") and v is not None and v is not False and v != ""]
        lines.append(f"  {param['name']} (default {param['default']}{'; ' if extras else ''}{'; '.join(extras)})")
        lines += _wrapped(param.get("description", ""))
    lines.append("  use_sim_time (default False; run_stack.py sets it when the sim runs)")
    return lines


def endpoint_lines(node: dict) -> list[str]:
    """Publications, subscriptions and services with their types and QoS, grouped by kind."""
    lines: list[str] = []
    for kind in ("publishes", "subscribes", "service"):
        rows = [e for e in node.get("endpoints", []) if e["kind"] == kind]
        if not rows:
            continue
        lines.append({"service": "services:"}.get(kind, f"{kind}:"))
        width = max(len(e["name"]) for e in rows)
        type_width = max(len(e["type"]) for e in rows)
        for e in rows:
            qos = "" if e.get("qos", "-") == "-" else f"  {e['qos']}"
            lines.append(f"  {e['name']:<{width}}  {e['type']:<{type_width}}{qos}".rstrip())
    return lines


def interface_text(module: str) -> str:
    """The parameters and endpoints of the node in ``module`` as help text ("" when not recorded)."""
    node = load_node_interface(module)
    if node is None:
        return ""
    return "\n".join(parameter_lines(node) + [""] + endpoint_lines(node))


def node_help(module: str, prog: str) -> str:
    """The full --help text of the node executable ``prog`` whose node class is in ``module``."""
    node = load_node_interface(module)
    usage = f"usage: {prog} [-h] [--ros-args [-r __ns:=/NAMESPACE] [-p NAME:=VALUE ...] [--params-file FILE] ...]"
    parts = [usage, ""]
    if node is None:
        parts += [f"ROS 2 node {module}. Its parameters and topics are not recorded: run "
                  "tools/gen_interfaces.py to write its package's interface.json.", ""]
    else:
        parts += [f"{prog}: {node.get('summary') or 'a ROS 2 node'}", "",
                  *_wrapped(f"Node {node['node_name']} ({module}.{node['class']}). Topics are listed as the node "
                            "creates them with its default parameters; relative names resolve in its namespace.",
                            indent=""), ""]
    parts += [ROS_ARGUMENTS.format(prog=prog), ""]
    if node is not None:
        parts += parameter_lines(node) + [""] + endpoint_lines(node)
    return "\n".join(parts).rstrip() + "\n"
