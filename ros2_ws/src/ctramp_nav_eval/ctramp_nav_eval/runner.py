"""Run ctramp-nav-eval's units on the local process pool or as Ray tasks (``--ray``), as they finish.

Both engines call the same unit function in a fresh process with one thread per library, so a
unit gives the same rows on either. Ray is ctramp_datasets.ray_runner's (connect, run_tasks); the
caller connects and shuts down. A task whose worker or node was lost is resubmitted up to
RAY_RETRIES times; a unit that raised is not (it returns its error, which is deterministic).
"""
from __future__ import annotations

import multiprocessing as mp
import signal
from collections.abc import Callable, Iterator

from ctramp_datasets.cli import _limit_threads as limit_threads

RAY_RETRIES = 2

# (key, rows, wall_s, error); rows is None for a Ray task that was lost every time (not recorded)
UnitResult = tuple[str, "list[dict] | None", float, str]


def _pool_worker_init() -> None:
    """One thread per library; Ctrl-C is the parent's to handle (it ends the pool), so a worker
    does not print a KeyboardInterrupt traceback of its own."""
    limit_threads()
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _ray_task(job: tuple) -> dict:
    """One Ray task: job = (key, fn, unit) -> run_tasks' status dict carrying fn(unit)."""
    key, fn, unit = job
    limit_threads()   # Ray workers get no pool initializer
    return {"seed": key, "ok": True, "result": fn(unit)}


def run_units(fn: Callable[[tuple], tuple], units: list[tuple], workers: int,
              on_ray: bool = False) -> Iterator[UnitResult]:
    """fn(unit) for every unit (unit[0] is its key), in completion order.

    on_ray: as Ray tasks of 1 CPU each (Ray must be connected: ray_runner.connect); otherwise a
    spawn pool of ``workers`` processes.
    """
    if not units:
        return
    if not on_ray:
        with mp.get_context("spawn").Pool(min(workers, len(units)), initializer=_pool_worker_init) as pool:
            yield from pool.imap_unordered(fn, units)
        return
    from ctramp_datasets import ray_runner
    results = ray_runner.run_tasks(_ray_task, [(u[0], fn, u) for u in units], RAY_RETRIES)
    try:
        for res in results:
            if "result" in res:
                yield tuple(res["result"])
            else:
                yield res["seed"], None, 0.0, f"{res['error']} (after {res['attempts']} attempts)"
    finally:
        results.close()   # cancels what is still pending
