"""How a process builds its nodes: NodeEntry, and the loader thread for the slow ones.

The inference node imports torch and loads its model, seconds of work. In a composed robot
process (run_stack.py --compose robot) the robot's mapping and navigator nodes would otherwise
wait for it before their first callback while the sim's /clock runs on, so a robot that predicts
would start mapping seconds of sim time after one that does not. An entry marked ``background``
is imported and constructed by BackgroundLoader instead, in spec order, while the executor
already spins the others, and joins them once it exists.

Thread safety: the loader thread only imports and constructs (a node that no executor holds
runs no callbacks). Whatever touches the executor or the other nodes (add_node, sharing the
/clock subscription, destroying) is done by the spinning thread, with what ``take()`` hands
over between two spin_once calls.

Stopping while a node loads: an import or a model load cannot be interrupted from outside its
thread, and a thread still inside C++ code at interpreter exit can abort the process. So the
spinning thread cancels the loader, stops its own nodes and waits a short while (``wait``);
if the loader is still busy, the caller ends the process with os._exit.
"""
from __future__ import annotations

import queue
import threading
from dataclasses import dataclass
from typing import Callable, Sequence, Union

from rclpy.node import Node

ErrorTypes = tuple[type[BaseException], ...]


@dataclass(frozen=True)
class NodeEntry:
    """One node of a process: a display name (e.g. ``mapping.robot1``), how to build it, and the
    exceptions that mean "bad configuration" when the factory raises them (or a function returning
    them, called just before the factory: their module may be the slow one).

    ``background``: build it on the loader thread while the other nodes already spin."""
    name: str
    factory: Callable[[], Node]
    config_errors: Union[ErrorTypes, Callable[[], ErrorTypes]] = ()
    background: bool = False

    def resolved_config_errors(self) -> ErrorTypes:
        return self.config_errors() if callable(self.config_errors) else tuple(self.config_errors)


@dataclass(frozen=True)
class LoadFailure:
    """A background entry whose import or construction raised."""
    name: str
    error: BaseException
    config_error: bool      # one of the configuration errors (exit 2), else a fault (exit 1)


class BackgroundLoader:
    """Builds entries one after another on a daemon thread; ``take()`` hands over what is ready.

    ``base_config_errors`` count as configuration errors for every entry (also when resolving an
    entry's own config_errors raises them)."""

    def __init__(self, entries: Sequence[NodeEntry], base_config_errors: ErrorTypes = ()) -> None:
        self.entries = list(entries)
        self.base_config_errors = tuple(base_config_errors)
        self._ready: queue.SimpleQueue[tuple[str, Node] | LoadFailure] = queue.SimpleQueue()
        self._cancelled = threading.Event()
        self._thread = threading.Thread(target=self._run, name="node-loader", daemon=True)

    def start(self) -> None:
        if self.entries:
            self._thread.start()

    def take(self) -> list[tuple[str, Node] | LoadFailure]:
        """What was built (or failed, which ends the loading) since the last call; never blocks."""
        out = []
        while True:
            try:
                out.append(self._ready.get_nowait())
            except queue.Empty:
                return out

    def cancel(self) -> None:
        """Start building no further entry (the one under way still completes or fails)."""
        self._cancelled.set()

    def wait(self, timeout_s: float) -> bool:
        """Wait up to timeout_s for the loader thread to end; whether it has."""
        if self._thread.ident is not None:
            self._thread.join(timeout_s)
        return not self._thread.is_alive()

    def _run(self) -> None:
        for entry in self.entries:
            if self._cancelled.is_set():
                return
            errors = self.base_config_errors
            try:
                errors += entry.resolved_config_errors()
                node = entry.factory()
            except BaseException as exc:  # noqa: BLE001 - handed to the spinning thread, which decides
                self._ready.put(LoadFailure(entry.name, exc, config_error=isinstance(exc, errors)))
                return
            self._ready.put((entry.name, node))
