"""One `main()` body for every CTrAMP node: init, signals, spin, clean shutdown.

rclpy's default signal handling raises KeyboardInterrupt wherever the main thread happens to
be; inside a subscription's take_message that surfaces as a pybind RuntimeError and a
traceback at Ctrl-C. Here SIGINT/SIGTERM only set a flag, the executor spins in 0.1 s slices,
and the node's optional ``on_shutdown()`` runs while the context is still valid (the
navigator sends its final zero cmd_vel there).

The executor is rclpy's EventsExecutor (rclpy.experimental, C++; Jazzy backport) unless the
environment sets ``CTRAMP_EXECUTOR=single`` (rclpy's SingleThreadedExecutor). The Python executor
rebuilds its wait set and walks every waitable on each spin; on 2 cores with six robots that
overhead was a third of the stack's CPU (docs/performance.md, change 9).

Exit codes: 0 clean stop, 2 configuration error at start-up (bad parameter, missing or
corrupt model file, unknown CTRAMP_EXECUTOR) — run_stack.py never restarts a node that exits with 2; 1 a callback raised.

``run_nodes`` spins several nodes in one process on one executor (ctramp_common.container,
run_stack.py --compose); ``run_node`` is the one-node case every node's ``main()`` uses. It
answers ``-h``/``--help`` (outside ``--ros-args``) from the package's generated interface.json
(ctramp_common.node_help) without building the node, and exits 0.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import traceback
from typing import Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ctramp_common.constants import DEFAULT_EXECUTOR, EXECUTOR_ENV, EXECUTORS
from ctramp_common.node_help import help_requested, node_help
from ctramp_common.node_loader import BackgroundLoader, LoadFailure, NodeEntry

CONFIG_ERROR_EXIT = 2
CONFIG_ERRORS = (ValueError, ParameterException, FileNotFoundError)   # from any node's construction
# at a stop, how long a node still loading may take to finish (ctramp_common.node_loader); short, for
# run_stack sends SIGTERM 1.5 s and SIGKILL 2.5 s after SIGINT (ctramp_stack.supervisor.stop_all)
LOADER_STOP_WAIT_S = 0.25


def run_node(factory: Callable[[], Node], name: str, args: list[str] | None = None,
             config_errors: tuple[type[BaseException], ...] | Callable[[], tuple[type[BaseException], ...]] = ()
             ) -> int:
    """Construct the node with ``factory`` and spin it until SIGINT/SIGTERM; return the exit code.

    With -h/--help among the non-ROS arguments, print the node's help (``name`` is the
    executable) and return 0. ``config_errors`` may be a function returning the tuple, for
    exception types whose module is slow to import (torch): it is called after the help check."""
    if help_requested(args):
        sys.stdout.write(node_help(_defining_module(factory), name))
        return 0
    if callable(config_errors):
        try:
            config_errors = config_errors()
        except KeyboardInterrupt:   # stopped (SIGINT) before the node existed: a clean stop, not a traceback
            return 0
    return run_nodes([NodeEntry(name, factory, config_errors)], args)


def _defining_module(factory: Callable[[], Node]) -> str:
    """The import name of the module defining factory (its real name when run as ``python -m``)."""
    module = sys.modules.get(getattr(factory, "__module__", ""))
    spec = getattr(module, "__spec__", None)
    return spec.name if spec is not None else getattr(factory, "__module__", "")


def run_nodes(entries: list[NodeEntry], args: list[str] | None = None, process_name: str | None = None,
              share_clock: bool = True) -> int:
    """Several nodes on one executor in this process (a component container); the exit code.

    0: clean stop; 2: a factory raised a configuration error (reported with the node's name;
    nodes already built are destroyed); 1: a callback raised. Policy for the last case: the
    exception is reported with the name of the node whose callback raised, then the whole
    process stops (every node's on_shutdown runs) so that the supervisor restarts it as a whole.

    Entries marked ``background`` are imported and built on a loader thread, in order, while the
    executor already spins the others (ctramp_common.node_loader): a robot's mapping and
    navigator do not wait for its inference node's torch import and model load. A configuration
    error there still exits 2, any other exception 1, after the running nodes' on_shutdown; a stop
    while one loads stops the running nodes and ends the process without waiting for the load.
    """
    process_name = process_name or (entries[0].name if len(entries) == 1 else "container")
    try:
        kind = executor_kind()
    except ValueError as exc:
        print(f"[{process_name}] error: {exc}", file=sys.stderr, flush=True)
        return CONFIG_ERROR_EXIT
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def request_stop(signum, frame) -> None:  # noqa: ARG001
        stop.set()

    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    built: list[tuple[str, Node]] = []
    for entry in entries:
        if stop.is_set():   # stopped while building: the nodes built are stopped below, no more are built
            break
        if entry.background:
            continue
        errors = CONFIG_ERRORS
        try:
            errors += entry.resolved_config_errors()
            built.append((entry.name, entry.factory()))
        except BaseException as exc:
            if not isinstance(exc, errors):
                raise
            print(f"[{entry.name}] error: {exc}", file=sys.stderr, flush=True)
            for _, node in built:
                node.destroy_node()
            rclpy.try_shutdown()
            return CONFIG_ERROR_EXIT
    sharer = ClockSharer() if share_clock else None
    executor = make_executor(kind)
    nodes: list[tuple[str, Node]] = []   # on the executor, in the order they joined

    def join(name: str, node: Node) -> None:   # on this (the spinning) thread only
        nodes.append((name, node))
        if sharer is not None:
            sharer.add(node)
        executor.add_node(node)

    for name, node in built:
        join(name, node)
    loader = BackgroundLoader([e for e in entries if e.background], CONFIG_ERRORS)
    if not stop.is_set():
        loader.start()
    code = 0
    try:
        while not stop.is_set() and rclpy.ok():
            for item in loader.take():
                if isinstance(item, LoadFailure):
                    code = report_load_failure(item, process_name, nodes)
                else:
                    join(*item)
            if code:
                break
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # noqa: BLE001 - reported by node name, then the process stops
        culprit = raising_node(exc, nodes)
        where = f"node {culprit}" if culprit else "a callback (node not identified)"
        if len(nodes) > 1:
            where += f" in {process_name} (stopping its nodes: {', '.join(n for n, _ in nodes)})"
        print(f"[{process_name}] error: {where} raised {type(exc).__name__}: {exc}\n"
              + "".join(traceback.format_exception(exc)), file=sys.stderr, flush=True)
        code = 1
    finally:
        loader.cancel()
        for name, node in nodes:
            hook = getattr(node, "on_shutdown", None)
            if hook is not None:
                try:
                    hook()
                except Exception as exc:  # noqa: BLE001 - shutdown must go on
                    print(f"[{name}] on_shutdown failed: {exc}", file=sys.stderr, flush=True)
        executor.shutdown(timeout_sec=1.0)
        loaded = loader.wait(LOADER_STOP_WAIT_S)
        never_joined = [item[1] for item in loader.take() if not isinstance(item, LoadFailure)]
        for node in [node for _, node in nodes] + never_joined:
            node.destroy_node()
        if not loaded:
            # a node is still importing or loading (seconds, not interruptible): this process's
            # nodes are stopped, so end it now rather than wait, and never with a thread in C++
            # code at interpreter exit (ctramp_common.node_loader)
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
        rclpy.try_shutdown()
    return code


def report_load_failure(failure: LoadFailure, process_name: str, nodes: list[tuple[str, Node]]) -> int:
    """Print why a background node could not be built; the exit code (2: configuration, 1: fault)."""
    if failure.config_error:
        print(f"[{failure.name}] error: {failure.error}", file=sys.stderr, flush=True)
        return CONFIG_ERROR_EXIT
    stopping = f" in {process_name} (stopping its nodes: {', '.join(n for n, _ in nodes)})" if nodes else ""
    print(f"[{process_name}] error: building node {failure.name}{stopping} raised "
          f"{type(failure.error).__name__}: {failure.error}\n" + "".join(traceback.format_exception(failure.error)),
          file=sys.stderr, flush=True)
    return 1


def executor_kind() -> str:
    """$CTRAMP_EXECUTOR, or the default when unset; ValueError naming the choices otherwise."""
    kind = os.environ.get(EXECUTOR_ENV, "") or DEFAULT_EXECUTOR
    if kind not in EXECUTORS:
        raise ValueError(f"{EXECUTOR_ENV}={kind!r} is not an executor; choose one of {', '.join(EXECUTORS)}")
    return kind


def make_executor(kind: str | None = None, context: rclpy.Context | None = None):
    """An executor of the given kind (one of EXECUTORS; None: executor_kind())."""
    kind = kind or executor_kind()
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"unknown executor {kind!r}; choose one of {', '.join(EXECUTORS)}")


def share_clock_subscription(nodes: list[Node]) -> int:
    """One /clock subscription for the given nodes (ClockSharer); returns how many were dropped."""
    sharer = ClockSharer()
    return sum(sharer.add(node) for node in nodes)


class ClockSharer:
    """One /clock subscription for every use_sim_time node of this process, nodes added one by one.

    Each rclpy node's TimeSource subscribes to /clock on its own, so a process of k nodes takes
    and runs k callbacks per /clock message (50 per second each). The first node's TimeSource
    drives the other nodes' clocks instead (TimeSource.attach_clock, as a node does for extra
    clocks). Uses rclpy's TimeSource internals (_time_source, _clock_sub; rclpy 7, Jazzy); a
    node whose internals differ keeps its own subscription. Call ``add`` on the thread that spins
    the executor: the shared TimeSource's /clock callback walks the clocks attached to it.
    """

    def __init__(self) -> None:
        self.shared = None   # the TimeSource whose subscription every node uses

    def add(self, node: Node) -> bool:
        """Drive node's clock from the shared subscription; whether its own one was dropped."""
        source = getattr(node, "_time_source", None)
        sub = getattr(source, "_clock_sub", None)
        if sub is None:
            return False
        if self.shared is None:
            self.shared = source
            return False
        node.destroy_subscription(sub)
        source._clock_sub = None
        self.shared.attach_clock(node.get_clock())
        return True


def raising_node(exc: BaseException, nodes: list[tuple[str, Node]]) -> str | None:
    """Name of the node whose method raised exc: the innermost traceback frame whose ``self``
    is one of the nodes (rclpy does not say which node a callback belonged to)."""
    by_id = {id(node): name for name, node in nodes}
    found = None
    tb = exc.__traceback__
    while tb is not None:
        owner = tb.tb_frame.f_locals.get("self")
        if owner is not None and id(owner) in by_id:
            found = by_id[id(owner)]
        tb = tb.tb_next
    return found
