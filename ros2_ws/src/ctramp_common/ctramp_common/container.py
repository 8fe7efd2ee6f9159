"""ctramp-container: several nodes in one process on one executor, like a ROS 2 component container.

    python -m ctramp_common.container --name robot1 --spec '[
        {"name": "mapping.robot1", "factory": "ctramp_mapping.mapping_node:MappingNode",
         "args": ["--ros-args", "-r", "__ns:=/robot1", "-p", "robot_id:=robot1"]},
        {"name": "inference.robot1", "factory": "ctramp_inference.inference_node:InferenceNode",
         "config_errors": ["ctramp_inference.predictor:ModelLoadError"], "background": true,
         "args": ["--ros-args", "-r", "__ns:=/robot1", "-p", "robot_id:=robot1"]}]'

Each node gets exactly the ROS arguments it would get as its own process, as the node's own
``cli_args`` (rclpy ``Node(cli_args=...)``): namespace remap, ``-p`` parameters and
``--params-file`` keep their precedence, so topics, QoS and parameters do not change. Node
classes are used as they are (they take ``**kwargs`` for Node).

--spec is a JSON list (or ``@file.json``) of {"name", "factory": "module:Class",
"config_errors": ["module:Exception", ...] (optional), "background": bool (optional), "args": [...]}.
Exit codes and the failure policy are those of ctramp_common.node_runtime.run_nodes: a callback
that raises is reported with its node's name and the whole process stops (exit 1) for the
supervisor to restart.

Modules are imported and nodes built in spec order before the executor spins, except for
``"background": true`` items: their modules (factory and config_errors) are imported and their
nodes built on a loader thread while the others already run (ctramp_common.node_loader; the
inference node: torch and the model take seconds). Such an item's module is only checked to exist
up front; a factory or exception name it lacks is a configuration error when it loads (exit 2).
"""
from __future__ import annotations

import argparse
import functools
import importlib
import importlib.util
import json
import sys
from pathlib import Path

from ctramp_common.node_runtime import CONFIG_ERROR_EXIT, NodeEntry, run_nodes


def load_object(path: str) -> object:
    """``package.module:Name`` -> the object."""
    module, sep, attr = path.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"expected 'module:Name', got {path!r}")
    return getattr(importlib.import_module(module), attr)


def entries_from_spec(spec: list[dict]) -> list[NodeEntry]:
    """NodeEntry list from the parsed --spec; ValueError naming what is wrong."""
    if not isinstance(spec, list) or not spec:
        raise ValueError("--spec must be a non-empty JSON list of nodes")
    entries = []
    for k, item in enumerate(spec):
        if not isinstance(item, dict) or not {"name", "factory"} <= item.keys():
            raise ValueError(f"--spec item {k} needs 'name' and 'factory', got {item!r}")
        unknown = item.keys() - {"name", "factory", "config_errors", "background", "args"}
        if unknown:
            raise ValueError(f"--spec item {item['name']!r}: unknown keys {sorted(unknown)}")
        if not isinstance(item.get("background", False), bool):
            raise ValueError(f"--spec item {item['name']!r}: 'background' must be true or false")
        name, paths = item["name"], [item["factory"], *item.get("config_errors", [])]
        args = [str(a) for a in item.get("args", [])]
        if item.get("background", False):
            for path in paths:
                check_module(name, path)
            entries.append(NodeEntry(name, functools.partial(build_node, name, item["factory"], args),
                                     functools.partial(load_objects, name, paths[1:]), background=True))
            continue
        cls, *errors = load_objects(name, paths)
        entries.append(NodeEntry(name, functools.partial(cls, cli_args=args), tuple(errors)))
    return entries


def load_objects(name: str, paths: list[str]) -> tuple:
    """The objects named ``module:Name``; ValueError naming the --spec item on failure."""
    try:
        return tuple(load_object(path) for path in paths)
    except (ImportError, AttributeError, ValueError) as exc:
        raise ValueError(f"--spec item {name!r}: {exc}") from exc


def build_node(name: str, factory: str, args: list[str]) -> object:
    """Import factory's module (on the loader thread) and build the node with its ROS arguments."""
    cls, = load_objects(name, [factory])
    return cls(cli_args=args)


def check_module(name: str, path: str) -> None:
    """ValueError unless ``module:Name`` is well formed and its module can be found (not imported:
    only its parent packages are)."""
    module, sep, attr = path.partition(":")
    try:
        if not sep or not module or not attr:
            raise ValueError(f"expected 'module:Name', got {path!r}")
        if importlib.util.find_spec(module) is None:
            raise ModuleNotFoundError(f"No module named {module!r}")
    except (ImportError, ValueError) as exc:
        raise ValueError(f"--spec item {name!r}: {exc}") from exc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="ctramp-container", description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", required=True, help="JSON list of nodes, or @FILE holding it")
    ap.add_argument("--name", default="container", help="process name used in messages")
    ap.add_argument("--separate-clocks", action="store_true",
                    help="keep one /clock subscription per node (default: one per process; benchmarks)")
    args = ap.parse_args(argv)
    try:
        text = Path(args.spec[1:]).read_text() if args.spec.startswith("@") else args.spec
        entries = entries_from_spec(json.loads(text))
    except (OSError, ValueError) as exc:  # json.JSONDecodeError is a ValueError
        print(f"[{args.name}] error: {exc}", file=sys.stderr, flush=True)
        return CONFIG_ERROR_EXIT
    except KeyboardInterrupt:  # SIGINT while importing the (foreground) node modules: a clean stop
        return 0
    return run_nodes(entries, args=None, process_name=args.name, share_clock=not args.separate_clocks)


if __name__ == "__main__":
    sys.exit(main())
