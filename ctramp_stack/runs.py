"""Run directories of run_stack.py: ``<log-dir>/<run>/checkpoints`` and which run was last.

A fresh run gets a new directory (so fresh, empty checkpoints); ``--resume`` reuses the one
named in ``<log-dir>/last_run``, whose checkpoints the mapping nodes then restore.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

DEFAULT_LOG_ROOT = Path(__file__).resolve().parents[1] / "logs"
LAST_RUN_FILE = "last_run"


def checkpoint_dir(run_dir: Path) -> Path:
    return run_dir / "checkpoints"


def last_run_dir(root: Path) -> Path | None:
    """The directory of the last run started under root, or None."""
    try:
        name = (root / LAST_RUN_FILE).read_text(encoding="utf-8").strip()
    except OSError:
        return None
    run = root / name
    return run if name and "/" not in name and run.is_dir() else None


def prepare_run_dir(root: Path | None, resume: bool) -> Path:
    """Create a fresh run directory under root (or return the last one when resume).

    FileNotFoundError when there is nothing to resume."""
    root = Path(root) if root is not None else DEFAULT_LOG_ROOT
    if resume:
        run = last_run_dir(root)
        if run is None:
            raise FileNotFoundError(f"--resume: no previous run under {root} (no {root / LAST_RUN_FILE})")
        checkpoint_dir(run).mkdir(parents=True, exist_ok=True)
        return run
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run = root / f"run-{stamp}-{os.getpid()}"
    checkpoint_dir(run).mkdir(parents=True, exist_ok=False)
    tmp = root / f".{LAST_RUN_FILE}.{os.getpid()}"
    tmp.write_text(run.name + "\n", encoding="utf-8")
    os.replace(tmp, root / LAST_RUN_FILE)
    return run
