"""Crash-safe checkpoints of a navigator's progress, plain Python (no rclpy).

A navigator killed mid-route would otherwise start its route again from the first goal (or,
on a sampled route, sample route 1 again): goals already reached are driven to twice and its
counters restart at zero. The checkpoint holds what it needs to go on where it was: the route,
the current goal index, whether it had finished, the route count (patrol samples route k with
seed + 1000 k) and the counters (reached, skipped, plans, recoveries; explore: frontiers
reached). The planned path is not kept: it is replanned from the current pose and map.

One JSON file per robot, ``<dir>/<robot_id>.navigator.json``, written atomically
(ctramp_common.atomic_file). ``load_progress`` checks everything before anything is applied
and raises CheckpointError naming what is wrong: another robot, another task, another route
than the given ``waypoints`` parameter, another format version, or a corrupt file.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ctramp_common.atomic_file import CheckpointError, atomic_write, load_or_refuse

FORMAT_VERSION = 1
COUNTERS = ("plans", "plan_failures", "recoveries", "reached", "skipped")


@dataclass(frozen=True)
class NavProgress:
    robot_id: str
    task: str
    waypoints: np.ndarray          # (n, 2) [m] map frame
    goal_index: int
    finished: bool
    routes: int                    # routes sampled so far (0 for given waypoints)
    stats: dict[str, int] = field(default_factory=dict)
    frontiers_reached: int = 0     # explore

    def key(self) -> tuple:
        """What changes when the progress does (a save is skipped when it did not)."""
        return (self.waypoints.tobytes(), self.goal_index, self.finished, self.routes,
                tuple(sorted(self.stats.items())), self.frontiers_reached)


def progress_path(directory: Path | str, robot_id: str) -> Path:
    return Path(directory) / f"{robot_id}.navigator.json"


def save_progress(path: Path | str, progress: NavProgress) -> None:
    body = {"format_version": FORMAT_VERSION, "robot_id": progress.robot_id, "task": progress.task,
            "waypoints": np.asarray(progress.waypoints, np.float64).reshape(-1, 2).tolist(),
            "goal_index": int(progress.goal_index), "finished": bool(progress.finished),
            "routes": int(progress.routes), "stats": {k: int(v) for k, v in progress.stats.items()},
            "frontiers_reached": int(progress.frontiers_reached)}
    data = json.dumps(body, allow_nan=False).encode()
    atomic_write(path, lambda f: f.write(data))


def _field(body: dict[str, Any], name: str, kind: type | tuple, path: Path) -> Any:
    value = body.get(name)
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise CheckpointError(f"corrupt navigator checkpoint {path}: field {name!r} is {value!r}")
    return value


def load_progress(path: Path | str, robot_id: str, task: str, given_waypoints: np.ndarray) -> NavProgress:
    """Read and check a checkpoint for this robot, task and route; FileNotFoundError if none.

    given_waypoints: the node's ``waypoints`` parameter ((0, 2) when the route is sampled); a
    checkpoint of another route is refused, so changing the parameter starts the new route."""
    path = Path(path)
    try:
        body = json.loads(path.read_bytes())
    except FileNotFoundError:
        raise
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"corrupt or truncated navigator checkpoint {path}: {type(exc).__name__}: {exc}") from None
    if not isinstance(body, dict):
        raise CheckpointError(f"corrupt navigator checkpoint {path}: not a JSON object")
    version = body.get("format_version")
    if version != FORMAT_VERSION:
        raise CheckpointError(f"navigator checkpoint {path} has format version {version!r}, "
                              f"this node reads {FORMAT_VERSION}")
    owner = _field(body, "robot_id", str, path)
    if owner != robot_id:
        raise CheckpointError(f"navigator checkpoint {path} belongs to robot {owner!r}, this is {robot_id!r}")
    saved_task = _field(body, "task", str, path)
    if saved_task != task:
        raise CheckpointError(f"navigator checkpoint {path} is for task {saved_task!r}, this node runs {task!r}")
    raw = _field(body, "waypoints", list, path)
    try:
        wp = np.asarray(raw, np.float64).reshape(-1, 2)
    except (ValueError, TypeError):
        raise CheckpointError(f"corrupt navigator checkpoint {path}: waypoints are not (x, y) pairs") from None
    if not np.isfinite(wp).all():
        raise CheckpointError(f"corrupt navigator checkpoint {path}: non-finite waypoints")
    given = np.asarray(given_waypoints, np.float64).reshape(-1, 2)
    if len(given) and not (given.shape == wp.shape and np.allclose(given, wp, atol=1e-6)):
        raise CheckpointError(f"navigator checkpoint {path} is for another route ({len(wp)} waypoints "
                              f"{np.round(wp, 2).tolist()}) than the waypoints parameter")
    goal = _field(body, "goal_index", int, path)
    if not 0 <= goal < max(len(wp), 1):
        raise CheckpointError(f"corrupt navigator checkpoint {path}: goal index {goal} outside {len(wp)} waypoints")
    stats = _field(body, "stats", dict, path)
    if set(stats) != set(COUNTERS) or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0
                                              for v in stats.values()):
        raise CheckpointError(f"corrupt navigator checkpoint {path}: counters {stats!r}")
    routes, reached = _field(body, "routes", int, path), _field(body, "frontiers_reached", int, path)
    if routes < 0 or reached < 0:
        raise CheckpointError(f"corrupt navigator checkpoint {path}: negative routes or frontiers_reached")
    return NavProgress(robot_id=owner, task=saved_task, waypoints=wp, goal_index=goal,
                       finished=_field(body, "finished", bool, path), routes=routes, stats=dict(stats),
                       frontiers_reached=reached)


class ProgressCheckpointer:
    """The navigator node's checkpoint file: restore once at start, save when the progress changed."""

    def __init__(self, directory: Path | str, robot_id: str) -> None:
        self.path = progress_path(directory, robot_id)
        self.robot_id = robot_id
        self.saves = 0
        self._saved: tuple | None = None

    def restore(self, task: str, given_waypoints: np.ndarray) -> NavProgress | None:
        """The checked checkpoint, None if there is none; CheckpointError if it is refused (the
        file is then renamed ``<name>.refused``, kept for inspection)."""
        progress = load_or_refuse(self.path, lambda path: load_progress(path, self.robot_id, task, given_waypoints))
        if progress is None:
            return None
        self._saved = progress.key()
        return progress

    def save_if_changed(self, progress: NavProgress) -> bool:
        if progress.key() == self._saved:
            return False
        save_progress(self.path, progress)
        self._saved = progress.key()
        self.saves += 1
        return True


def capture_progress(robot_id: str, task: str, nav: Any, explorer: Any | None, routes: int) -> NavProgress:
    """The progress of a Navigator (and its Explorer, task explore) as a checkpoint."""
    waypoints, goal, finished, stats = nav.progress()
    return NavProgress(robot_id, task, waypoints, goal, finished, routes, stats,
                       explorer.reached if explorer is not None else 0)


def apply_progress(progress: NavProgress, nav: Any, explorer: Any | None) -> None:
    """Go on where a checkpoint left off. Explore: frontiers come from the map again, so only the
    counters carry over. ValueError (from the navigator) on an inconsistent checkpoint."""
    if explorer is None:
        nav.restore_progress(progress.waypoints, progress.goal_index, progress.finished, progress.stats)
    else:
        nav.restore_progress(np.zeros((0, 2)), 0, False, progress.stats)
        explorer.reached = progress.frontiers_reached
