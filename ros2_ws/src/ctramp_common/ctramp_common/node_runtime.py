"""One `main()` body for every CTrAMP node: init, signals, spin, clean shutdown.

rclpy's default signal handling raises KeyboardInterrupt wherever the main thread happens to
be; inside a subscription's take_message that surfaces as a pybind RuntimeError and a
traceback at Ctrl-C. Here SIGINT/SIGTERM only set a flag, the executor spins in 0.1 s slices,
and the node's optional ``on_shutdown()`` runs while the context is still valid (the
navigator sends its final zero cmd_vel there).

Exit codes: 0 clean stop, 2 configuration error at start-up (bad parameter, missing or
corrupt model file) — run_stack.py never restarts a node that exits with 2.
"""
from __future__ import annotations

import signal
import sys
import threading
from typing import Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

CONFIG_ERROR_EXIT = 2


def run_node(factory: Callable[[], Node], name: str, args: list[str] | None = None,
             config_errors: tuple[type[BaseException], ...] = ()) -> int:
    """Construct the node with ``factory`` and spin it until SIGINT/SIGTERM; return the exit code."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def request_stop(signum, frame) -> None:  # noqa: ARG001
        stop.set()

    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    try:
        node = factory()
    except (ValueError, ParameterException, FileNotFoundError, *config_errors) as exc:
        print(f"[{name}] error: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return CONFIG_ERROR_EXIT
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        hook = getattr(node, "on_shutdown", None)
        if hook is not None:
            try:
                hook()
            except Exception as exc:  # noqa: BLE001 - shutdown must go on
                print(f"[{name}] on_shutdown failed: {exc}", file=sys.stderr, flush=True)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
