"""``python -m ctramp_common.child_entry MODULE [ARGS...]``: run MODULE as ``python -m MODULE``
would, except that a SIGINT while it is still starting is a quiet stop instead of a traceback.

run_stack's supervisor stops every child with SIGINT, then SIGTERM and SIGKILL, as ROS 2 launch
does (ctramp_stack.supervisor.stop_all). A child stopped within a second or two of its start is
still starting. It may be in the interpreter's own start-up (the site module and the virtual
environment's .pth files), which prints "Fatal Python error" and a traceback on SIGINT, or
importing rclpy, torch or its node module, where Python raises KeyboardInterrupt. Once a node
runs, ctramp_common.node_runtime handles SIGINT and SIGTERM itself. This wrapper covers the time
before that, in two steps:
- ``guarded`` starts the interpreter with SIGINT ignored. ``sh``'s ``trap '' INT`` is kept
  through ``exec``, the same pid, as with ``nice``.
- ``main`` restores Python's SIGINT handling as its first step, and turns a KeyboardInterrupt
  from the module's imports into exit 0.
A SIGINT that arrives while it is ignored is lost, and the supervisor's SIGTERM 1.5 s later ends
the child quietly (Python's default for SIGTERM). The wrapper imports nothing but the standard
library, so it adds nothing to a start.
"""
from __future__ import annotations

import runpy
import shutil
import signal
import sys

USAGE = "usage: python -m ctramp_common.child_entry MODULE [ARGS...]"


SH = shutil.which("sh")
IGNORE_SIGINT = ["trap '' INT; exec \"$@\"", "child_entry"]   # sh -c SCRIPT NAME ARGS...


def guarded(argv: list[str]) -> list[str]:
    """``[python, -m, MODULE, ...]`` -> the same run through this wrapper, started with SIGINT
    ignored (where there is a ``sh``); other argv unchanged."""
    if len(argv) < 3 or argv[1] != "-m" or argv[2] == __spec__.name:
        return list(argv)
    wrapped = [argv[0], "-m", __spec__.name, *argv[2:]]
    return [SH, "-c", *IGNORE_SIGINT, *wrapped] if SH else wrapped


def main() -> int:
    signal.signal(signal.SIGINT, signal.default_int_handler)   # guarded() started us with it ignored
    if len(sys.argv) < 2 or sys.argv[1].startswith("-"):
        print(USAGE, file=sys.stderr)
        return 2
    module = sys.argv[1]
    sys.argv = [sys.argv[0], *sys.argv[2:]]   # run_module sets argv[0] to the module's file
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    except KeyboardInterrupt:   # stopped before the module installed its handlers: a clean stop
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
