"""Run the per-environment jobs of ctramp-generate-dataset as Ray tasks (``--ray [ADDRESS]``).

    ray start --head --port 6379                      # on the head node
    ray start --address HEAD:6379                     # on every other node
    ctramp-generate-dataset --out /shared/bags --seeds 0:2000 --ray HEAD:6379

Each task runs the same ``cli.generate_one`` as the process pool, so a seed gives the same bag
and DONE file whichever engine ran it; ``--out`` must be a filesystem every node sees (NFS), since
the workers write the bags and the driver checks DONE files for resume.

Retries are ours, not Ray's (tasks get ``max_retries=0``): a task that died (worker crash, lost
node) or returned a failure is resubmitted up to ``retries`` times, then reported once, by seed.
Ray is an optional extra (``requirements-ray.txt``); it is imported only when --ray is given.
"""
from __future__ import annotations

import socket
import time
from collections.abc import Callable, Iterable, Iterator
from urllib.parse import urlparse

CONNECT_TIMEOUT_S = 10.0  # the probe of a cluster address; the whole failure stays well under 30 s
LOCAL_OBJECT_STORE_BYTES = 200 * 1024**2  # results are small dicts; the bags go to --out, not the store


class RayUnavailable(RuntimeError):
    """Ray is not installed, or the cluster address cannot be reached."""


def _import_ray():
    try:
        import ray
    except ImportError as exc:
        raise RayUnavailable("--ray needs the optional Ray extra: "
                             ".venv/bin/pip install -r requirements-ray.txt") from exc
    return ray


def _probe(address: str, timeout_s: float) -> None:
    """Fail fast on an unreachable HOST:PORT or ray://HOST:PORT (ray.init itself retries for minutes)."""
    parsed = urlparse(address if "://" in address else f"tcp://{address}")
    if parsed.hostname is None or parsed.port is None:
        raise RayUnavailable(f"--ray {address!r}: expected auto, local, HOST:PORT or ray://HOST:PORT")
    try:
        with socket.create_connection((parsed.hostname, parsed.port), timeout=timeout_s):
            pass
    except OSError as exc:
        raise RayUnavailable(f"--ray {address}: cannot reach a Ray cluster at {parsed.hostname}:{parsed.port} "
                             f"within {timeout_s:.0f} s ({exc}); start one with `ray start --head` "
                             "or use --ray local") from exc


def connect(address: str, workers: int, timeout_s: float = CONNECT_TIMEOUT_S) -> bool:
    """Start or join Ray. Returns True when this call initialised Ray (the caller shuts it down).

    ``local``: a private single-machine instance with ``workers`` CPUs; ``auto``: the cluster this
    machine belongs to (RAY_ADDRESS or a local ``ray start``); anything else: a cluster address.
    An already initialised Ray (a test's, a notebook's) is reused as it is.
    """
    ray = _import_ray()
    if ray.is_initialized():
        return False
    kwargs = dict(include_dashboard=False, logging_level="warning", log_to_driver=True)
    try:
        if address == "local":
            ray.init(num_cpus=workers, object_store_memory=LOCAL_OBJECT_STORE_BYTES, **kwargs)
        else:
            if address != "auto":
                _probe(address, timeout_s)
            ray.init(address=address, **kwargs)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        if isinstance(exc, RayUnavailable):
            raise
        raise RayUnavailable(f"--ray {address}: cannot connect to Ray: {exc}") from exc
    return True


def shutdown() -> None:
    _import_ray().shutdown()


def run_tasks(fn: Callable[[tuple], dict], jobs: Iterable[tuple], retries: int = 2) -> Iterator[dict]:
    """Yield ``fn(job)``'s status dicts as tasks finish (any order), retrying failures.

    ``fn`` follows generate_one's contract: it returns ``{"seed", "ok", ...}`` and never raises; a
    Ray-level error (the task's worker or node died) is turned into the same kind of dict. A result
    with ``enospc`` is not retried (the disk is full for every task). Closing the iterator early
    cancels the tasks still pending.
    """
    ray = _import_ray()
    remote = ray.remote(num_cpus=1, max_retries=0)(fn)
    pending: dict = {}  # ObjectRef -> (job, attempt)
    for job in jobs:
        pending[remote.remote(job)] = (job, 0)
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            ref = done[0]
            job, attempt = pending.pop(ref)
            try:
                res = ray.get(ref)
            except ray.exceptions.RayError as exc:  # lost task: worker crash, node died, cancelled
                res = {"seed": job[0], "ok": False, "enospc": False, "error": f"Ray task lost: {exc!r}"}
            if not res["ok"] and not res.get("enospc") and attempt < retries:
                time.sleep(0.5 * (attempt + 1))  # let a restarting node come back
                pending[remote.remote(job)] = (job, attempt + 1)
                continue
            yield dict(res, attempts=attempt + 1)
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
