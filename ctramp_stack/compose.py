"""Which nodes share a process: run_stack.py --compose none | robot | all.

build_specs() describes one process per node (``python -m <node module> --ros-args ...``);
compose() regroups those into ctramp_common.container processes, each node keeping exactly
its ROS arguments (namespace, parameters, --params-file), so topics, QoS and parameters are
the same in every mode.

- none:  one process per node (the layout before composition);
- robot: per robot one process ``robotN`` holding its mapping, navigator and inference nodes;
  the sim and the relay stay processes of their own. The inference node is built in the
  background (BACKGROUND_NODES): the mapping and navigator run while it imports torch and loads
  its model, so a robot with the prediction starts as early in sim time as one without;
- all:   one process ``stack`` holding every node (the recorder, a tool, stays apart).

A composed process is restartable only if every node in it is; when it exits, the supervisor
says which nodes it held.

Priorities (run_stack.py --nice N): the simulator publishes /clock, so every node's time waits on
it, and the recorder must not fall behind; every other process runs at niceness N (default 5).
On 2 cores shared by eight processes the sim then gets the CPU when its tick is due and the
robots' work, which follows sim time, fills the rest (docs/performance.md, change 9). A composed
process takes the lowest niceness of its nodes (``all`` holds the sim: niceness 0).

Scheduling policy (run_stack.py --sched, default normal): ``batch`` also runs the niced processes
as Linux SCHED_BATCH, so that a robot process woken by one of the sim's publishes is not let
preempt the sim mid-tick. Measured with six robots on a 2-core AMD EPYC it made no difference
within run-to-run noise (RTF 0.90 and 1.00 against 0.98 and 0.97; docs/performance.md), so it is
an option, not the default.
"""
from __future__ import annotations

import dataclasses
import json
import sys

COMPOSE_MODES = ("none", "robot", "all")
DEFAULT_COMPOSE = "robot"
DEFAULT_NICE = 5
SCHED_POLICIES = ("batch", "normal")
DEFAULT_SCHED = "normal"

# node module -> (Node class, exceptions that mean a configuration error), as in each main()
NODE_CLASSES: dict[str, tuple[str, tuple[str, ...]]] = {
    "ctramp_sim.sim_node": ("SimNode", ("ctramp_sim.sim_config:ParameterError",)),
    "ctramp_mapping.mapping_node": ("MappingNode", ()),
    "ctramp_navigation.navigator_node": ("NavigatorNode", ()),
    "ctramp_inference.inference_node": ("InferenceNode", ("ctramp_inference.predictor:ModelLoadError",)),
    "ctramp_relay.relay_node": ("RelayNode", ()),
}
# built on the container's loader thread while the process's other nodes already spin: torch and
# the model take seconds, and a robot's mapping and navigator must not start later in sim time for it
BACKGROUND_NODES = frozenset({"ctramp_inference.inference_node"})


def _node_item(spec) -> dict | None:
    """The container --spec item for a ChildSpec that runs one known node module, else None."""
    argv = spec.argv
    if len(argv) < 3 or argv[1] != "-m" or argv[2] not in NODE_CLASSES:
        return None
    cls, errors = NODE_CLASSES[argv[2]]
    return {"name": spec.name, "factory": f"{argv[2]}:{cls}", "config_errors": list(errors),
            "background": argv[2] in BACKGROUND_NODES, "args": argv[3:]}


def _group_key(name: str, mode: str) -> str | None:
    if mode == "all":
        return "stack"
    if mode == "robot" and "." in name:
        return name.rsplit(".", 1)[1]     # mapping.robot1 -> robot1
    return None


def compose(specs: list, mode: str) -> list:
    """specs regrouped per mode (see the module docstring); order kept by first member."""
    if mode not in COMPOSE_MODES:
        raise ValueError(f"compose mode must be one of {', '.join(COMPOSE_MODES)}, got {mode!r}")
    out: list = []
    groups: dict[str, list] = {}
    for spec in specs:
        key = _group_key(spec.name, mode) if _node_item(spec) is not None else None
        if key is None:
            out.append(spec)
            continue
        if key not in groups:
            groups[key] = []
            out.append(key)
        groups[key].append(spec)
    result = []
    for entry in out:
        if isinstance(entry, str):
            members = groups[entry]
            if len(members) == 1:
                result.append(members[0])
                continue
            items = [_node_item(m) for m in members]
            argv = [sys.executable, "-m", "ctramp_common.container", "--name", entry, "--spec", json.dumps(items)]
            result.append(dataclasses.replace(members[0], name=entry, argv=argv,
                                              restartable=all(m.restartable for m in members),
                                              order=max(m.order for m in members),
                                              nice=min(m.nice for m in members),
                                              batch=all(m.batch for m in members),
                                              nodes=tuple(m.name for m in members)))
        else:
            result.append(entry)
    return result
