"""ctramp-viewer: the team's maps in a browser, live, or CTrAMP's draw-a-trajectory page.

    ctramp-viewer                                  # live page of any running stack (or ctramp-play)
    ctramp-viewer --port 8080 --host 127.0.0.1 --robots 2
    ctramp-viewer --retrieval --model-dir models --data data/viewer_pool   # thesis 4.3.3 page
    ctramp-viewer-pool --out data/viewer_pool      # builds that pool of 1,000 test maps (~20 s)

Live mode is a ROS node ("viewer") plus a web server in one process; it serves on
127.0.0.1 unless --host says otherwise, and stops cleanly on SIGINT/SIGTERM. Retrieval mode
needs no ROS graph. Exit code 2 = configuration error (busy port, missing model or pool).
Arguments after --ros-args go to the node (e.g. -p robot_ids:="[robot1, robot2]").
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from ctramp_common.node_help import interface_text

CONFIG_ERROR_EXIT = 2


def parse_args(argv: list[str]) -> argparse.Namespace:
    node = interface_text("ctramp_viewer.viewer_node")   # generated with docs/interfaces.md
    epilog = __doc__ + (f"\nThe live mode's node (set its parameters after --ros-args):\n\n{node}" if node else "")
    ap = argparse.ArgumentParser(prog="ctramp-viewer", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=epilog)
    ap.add_argument("--port", type=int, default=8080, help="TCP port (default 8080; 0 = any free port)")
    ap.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1, this machine only)")
    ap.add_argument("--robots", type=int, default=0,
                    help="show robot1..robotN (default 0: find robots in the ROS graph)")
    ap.add_argument("--update-rate", type=float, default=2.0, help="page updates per second per panel (default 2)")
    ap.add_argument("--retrieval", action="store_true", help="serve the retrieval / what-if page instead")
    ap.add_argument("--model-dir", type=Path, default=Path("models"), help="trained weights (retrieval mode)")
    ap.add_argument("--data", type=Path, default=None,
                    help="pool directory (dataset shard format); built there first when it does not exist")
    ap.add_argument("--pool-size", type=int, default=1000, help="maps in the retrieval pool (default 1000)")
    ap.add_argument("--k", type=int, default=10, help="maps retrieved per stroke (default 10)")
    args = ap.parse_args(argv)
    if not 0 <= args.port <= 65535:
        ap.error(f"--port must be 0..65535, got {args.port}")
    if not args.update_rate > 0:
        ap.error(f"--update-rate must be > 0, got {args.update_rate}")
    if args.retrieval and args.data is None:
        ap.error("--retrieval needs --data DIR (a pool; `ctramp-viewer-pool --out DIR` builds one)")
    if not 1 <= args.k <= 100 or args.pool_size < 1:
        ap.error("--k must be 1..100 and --pool-size >= 1")
    return args


def _wait_for_signal() -> None:
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    while not stop.wait(0.5):
        pass


def run_retrieval(args: argparse.Namespace) -> int:
    from ctramp_viewer.pool import PoolError, load_pool
    from ctramp_viewer.pool_builder import build_pool
    from ctramp_viewer.retrieval_engine import RetrievalEngine
    from ctramp_viewer.server import WebServer, create_app
    from ctramp_inference.models.serialization import ModelLoadError

    try:
        if not args.data.exists():
            print(f"[ctramp-viewer] {args.data} does not exist: building a pool of {args.pool_size} maps there",
                  flush=True)
            build_pool(args.data, n_maps=args.pool_size)
        pool = load_pool(args.data, cells=_model_cells(args.model_dir), pool_size=args.pool_size)
        engine = RetrievalEngine(args.model_dir, pool, cache_dir=args.data)
        server = WebServer(create_app(engine=engine, default_k=args.k), args.host, args.port)
    except (PoolError, ModelLoadError, ValueError, OSError) as exc:
        print(f"[ctramp-viewer] error: {exc}", file=sys.stderr, flush=True)
        return CONFIG_ERROR_EXIT
    server.start()
    how = "read from the cache" if engine.embeddings_cached else "computed"
    print(f"[ctramp-viewer] retrieval page on {server.url} ({pool.description}; map embeddings {how} in "
          f"{engine.embed_seconds:.1f} s; methods {', '.join(engine.predictors)})", flush=True)
    try:
        _wait_for_signal()
    finally:
        server.stop()
    return 0


def _model_cells(model_dir: Path) -> int:
    from ctramp_inference.models.serialization import load_json

    return int(load_json(model_dir / "ctramp.json")["config"]["map_cells"])


def run_live(args: argparse.Namespace, ros_args: list[str]) -> int:
    from ctramp_common.node_runtime import run_node
    from ctramp_viewer.server import LiveHub, WebServer, create_app
    from ctramp_viewer.state import ViewerState
    from ctramp_viewer.viewer_node import ViewerNode

    state = ViewerState()
    hub = LiveHub(state, args.update_rate, log=lambda text: print(f"[ctramp-viewer] {text}", flush=True))
    try:
        server = WebServer(create_app(hub=hub), args.host, args.port)
    except ValueError as exc:
        print(f"[ctramp-viewer] error: {exc}", file=sys.stderr, flush=True)
        return CONFIG_ERROR_EXIT
    server.start()
    print(f"[ctramp-viewer] live page on {server.url}", flush=True)
    overrides = []
    if args.robots > 0:
        from rclpy.parameter import Parameter

        overrides = [Parameter("robot_ids", Parameter.Type.STRING_ARRAY,
                               [f"robot{k}" for k in range(1, args.robots + 1)])]
    try:
        return run_node(lambda: ViewerNode(state, parameter_overrides=overrides), "ctramp-viewer",
                        ["ctramp-viewer", *ros_args])
    finally:
        server.stop()


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: list[str] = []
    if "--ros-args" in argv:
        cut = argv.index("--ros-args")
        argv, ros_args = argv[:cut], argv[cut:]
    args = parse_args(argv)
    return run_retrieval(args) if args.retrieval else run_live(args, ros_args)


if __name__ == "__main__":
    sys.exit(main())
