"""Which model files the stack's inference nodes will load: only the selected methods' files.

A ``--params`` file may select ``method`` for the inference nodes (all of them, ``/**/inference``,
or one, ``/robot2/inference``); run_stack checks the files of every method so selected, and of
the node's default method (ctramp_common.constants) when a node is left on it. Plain Python (PyYAML, no rclpy).
"""
from __future__ import annotations

from pathlib import Path

import yaml

from ctramp_common.constants import DEFAULT_PREDICTION_METHOD as DEFAULT_METHOD  # the node's default `method`
NODE_NAME = "inference"


def _targets_inference(key: str) -> bool:
    """True for parameter-file node keys that match an inference node (/**, /**/inference, ...)."""
    last = str(key).rstrip("/").rsplit("/", 1)[-1]
    return last in (NODE_NAME, "*", "**")


def inference_methods(params_file: Path | None, robots: list[str]) -> list[str]:
    """Methods the inference node of each robot will run, per the parameter file (deduplicated)."""
    per_robot = {r: DEFAULT_METHOD for r in robots}
    if params_file is None:
        return [DEFAULT_METHOD]
    data = yaml.safe_load(Path(params_file).read_text()) or {}
    general, specific = None, {}
    for key, block in data.items() if isinstance(data, dict) else ():
        method = ((block or {}).get("ros__parameters") or {}).get("method") if isinstance(block, dict) else None
        if method is None or not _targets_inference(key):
            continue
        parts = [p for p in str(key).split("/") if p]
        robot = parts[0] if len(parts) == 2 and parts[0] in per_robot else None
        if robot is None:
            general = str(method)
        else:
            specific[robot] = str(method)
    for r in robots:
        per_robot[r] = specific.get(r, general or DEFAULT_METHOD)
    return sorted(set(per_robot.values()))


def missing_models(model_dir: Path, methods: list[str]) -> list[str]:
    """Files (relative to model_dir) the selected methods need that are not there."""
    try:
        from ctramp_inference.predictor import required_model_files
    except ImportError:
        return ["ctramp_inference.predictor (not installed)"]
    missing: list[str] = []
    for method in methods:
        try:
            files = required_model_files(method)
        except ValueError as exc:       # an unknown method: the node would exit 2 on it too
            return [f"method {method!r} ({exc})"]
        missing += [f for f in files if not (Path(model_dir) / f).is_file()]
    return missing
