#!/usr/bin/env python3
"""Start the whole CTrAMP-ROS stack as separate processes (ROS 2 launch is not available).

    python run_stack.py                       # 2 robots, headless, until Ctrl-C
    python run_stack.py --robots 3 --seed 1000007 --duration 120 --record runs/live.bag
    python run_stack.py --no-sim --robots 2   # real robots: drivers publish odom + points
    python run_stack.py --viewer              # plus the live web viewer on http://127.0.0.1:8080/
    python run_stack.py --task explore --duration 300   # team exploration until 80% coverage or 300 s

Processes: ctramp_sim (world, unless --no-sim), per robot: mapping, navigator and inference,
the trajectory relay, and optionally the recorder and the web viewer (--viewer). Each child's output is prefixed with its
name. Supervision policy (see README "Supervision"): a child that exits is reported by name
with its exit code; per-robot nodes and the relay are restarted up to --max-restarts times,
except on exit code 2 (configuration error: missing/corrupt model, bad parameter), which shuts
the stack down, as does the death of the sim or the recorder. Each start is a fresh run in
<log-dir>/<run>/ (mapping and navigator checkpoints in its checkpoints/); --resume continues the last one. Ctrl-C / SIGTERM stops every
child within 5 s (SIGINT, then SIGTERM, then SIGKILL) and finalizes a recording.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ctramp_common.constants import DEFAULT_EXECUTOR, EXECUTOR_ENV, EXECUTORS  # plain Python
from ctramp_stack.compose import COMPOSE_MODES, DEFAULT_COMPOSE, DEFAULT_NICE, DEFAULT_SCHED, SCHED_POLICIES  # noqa: E501
from ctramp_sim.odom_noise_presets import ODOM_NOISE_PRESETS  # plain Python, no pybullet

REPO_ROOT = Path(__file__).resolve().parent
VENV_PYTHON = REPO_ROOT / ".venv" / "bin" / "python"


def _reexec_in_venv() -> None:
    """Run under the project's virtual environment when started with another python."""
    if VENV_PYTHON.exists() and Path(sys.prefix).resolve() != (REPO_ROOT / ".venv").resolve():
        os.execv(str(VENV_PYTHON), [str(VENV_PYTHON), *sys.argv])


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robots", type=int, default=2, help="number of robots, 1..6 (default 2)")
    p.add_argument("--seed", type=int, default=1_000_001,
                   help="environment seed; the default lies in the test range training never saw")
    p.add_argument("--comm-range", type=float, default=10.0, help="relay communication range c [m]")
    p.add_argument("--duration", type=float, default=0.0,
                   help="stop after this many seconds of wall time (0 = until Ctrl-C)")
    p.add_argument("--gui", action="store_true", help="open the pybullet GUI")
    p.add_argument("--record", type=Path, default=None,
                   help="record every topic into this rosbag2 (MCAP) directory")
    p.add_argument("--params", type=Path, default=None,
                   help="ROS 2 parameter YAML passed to every node (--params-file)")
    p.add_argument("--no-sim", action="store_true",
                   help="do not start the simulator: real drivers publish /robotN/odom and /robotN/points")
    p.add_argument("--no-inference", action="store_true", help="do not start the inference nodes")
    p.add_argument("--navigate", action="store_true",
                   help="with --no-sim: also run the navigators, which publish /robotN/cmd_vel to the drivers "
                        "(waypoints from the --params file, else sampled from /world/ground_truth)")
    p.add_argument("--odom-noise", default="none", metavar="PRESET",
                   help=f"sim odometry noise and drift: {', '.join(ODOM_NOISE_PRESETS)} (default none; "
                        "ctramp_sim/odom_noise_presets.py)")
    p.add_argument("--model-dir", type=Path, default=REPO_ROOT / "models", help="trained weights")
    p.add_argument("--real-time", type=float, default=1.0,
                   help="sim speed target as a real-time factor (0 = as fast as possible)")
    p.add_argument("--max-restarts", type=int, default=2, help="restarts per per-robot node")
    p.add_argument("--compose", choices=COMPOSE_MODES, default=DEFAULT_COMPOSE,
                   help="nodes per process: none = one process per node, robot = one process per robot "
                        f"(mapping, navigator, inference), all = every node in one (default {DEFAULT_COMPOSE})")
    p.add_argument("--executor", choices=EXECUTORS, default=DEFAULT_EXECUTOR,
                   help="rclpy executor of every node process: events = rclpy's EventsExecutor (C++), single = "
                        f"its SingleThreadedExecutor (default {DEFAULT_EXECUTOR}; docs/performance.md)")
    p.add_argument("--nice", type=int, default=DEFAULT_NICE,
                   help="niceness of every node process except the simulator (the clock source) and the "
                        f"recorder, 0..19 (default {DEFAULT_NICE}; 0 = all equal; docs/performance.md)")
    p.add_argument("--sched", choices=SCHED_POLICIES, default=DEFAULT_SCHED,
                   help="scheduling policy of those niced processes: batch = Linux SCHED_BATCH (a robot process "
                        "woken by a message does not preempt the sim mid-tick), normal = Linux's default policy "
                        f"(default {DEFAULT_SCHED}; docs/performance.md)")
    p.add_argument("--log-dir", type=Path, default=None,
                   help="also write each child's log here; runs (with their map checkpoints) live in "
                        "<log-dir>/<run>/ (default logs/)")
    p.add_argument("--resume", action="store_true",
                   help="continue the last run: mapping and navigator nodes restore its checkpoints (default: a fresh run)")
    p.add_argument("--status-period", type=float, default=2.0, help="status line period [s]")
    p.add_argument("--task", choices=("patrol", "explore", "waypoints"), default="patrol",
                   help="patrol (default): each robot drives sampled routes, a new one after each, for as "
                        "long as the stack runs; explore: team frontier exploration until --coverage-goal or "
                        "--duration; waypoints: one sampled route, then the robot parks")
    p.add_argument("--coverage-goal", type=float, default=0.8,
                   help="explore: stop when the team's coverage of the map reaches this fraction")
    p.add_argument("--viewer", type=int, nargs="?", const=8080, default=None, metavar="PORT",
                   help="also serve the live web viewer (ctramp-viewer) on PORT (default 8080)")
    p.add_argument("--viewer-host", default="127.0.0.1",
                   help="address the viewer binds (default 127.0.0.1: this machine only)")
    args = p.parse_args(argv)
    if not 1 <= args.robots <= 6:
        p.error(f"--robots must be 1..6, got {args.robots}")
    if not 0.0 < args.coverage_goal <= 1.0:
        p.error(f"--coverage-goal must be in (0, 1], got {args.coverage_goal}")
    if not 0 <= args.nice <= 19:
        p.error(f"--nice must be 0..19, got {args.nice}")
    if args.comm_range <= 0:
        p.error(f"--comm-range must be > 0 m, got {args.comm_range}")
    if args.duration < 0:
        p.error(f"--duration must be >= 0, got {args.duration}")
    if args.viewer is not None and not 1 <= args.viewer <= 65535:
        p.error(f"--viewer port must be 1..65535, got {args.viewer}")
    if args.odom_noise not in ODOM_NOISE_PRESETS:
        p.error(f"--odom-noise: unknown preset {args.odom_noise!r}; choose one of {', '.join(ODOM_NOISE_PRESETS)}")
    if args.odom_noise != "none" and args.no_sim:
        p.error("--odom-noise sets the simulator's odometry noise; it has no effect with --no-sim")
    if args.params is not None and not args.params.is_file():
        p.error(f"--params: no such file {args.params}")
    return args


def configure_environment() -> None:
    """DDS stays on this host; the stack gets its own domain unless the user chose one."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", "42")
    os.environ.setdefault("PYTHONUNBUFFERED", "1")


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    configure_environment()
    os.environ[EXECUTOR_ENV] = args.executor  # every child's node_runtime reads it
    from ctramp_stack.supervisor import run  # noqa: E402  (after the environment is set)

    return run(args)


if __name__ == "__main__":
    _reexec_in_venv()
    try:
        sys.exit(main())
    except KeyboardInterrupt:   # Ctrl-C while still importing, before the supervisor's handler: nothing runs yet
        sys.exit(0)
