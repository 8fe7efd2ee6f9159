"""Crash-safe file replacement, shared by every node that checkpoints state (no rclpy).

``atomic_write(path, write)`` calls ``write(f)`` on a temp file in the target's directory, then
fsync, ``os.replace`` and an fsync of the directory. A reader therefore sees either the previous
complete file or the new one, never a half-written one, even when the writer is killed with
SIGKILL mid-write; a failed write leaves no temp file behind.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import BinaryIO, Callable, TypeVar

T = TypeVar("T")


class CheckpointError(ValueError):
    """A checkpoint that must not be loaded; the message says which file and why."""


def atomic_write(path: Path | str, write: Callable[[BinaryIO], None]) -> None:
    """Replace ``path`` with what ``write`` writes (OSError on a full or read-only disk)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def fsync_dir(directory: Path | str) -> None:
    """Make a rename in ``directory`` durable (POSIX; a no-op where directories cannot be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def load_or_refuse(path: Path | str, load: Callable[[Path], T]) -> T | None:
    """``load(path)``, or None when there is no file. When load refuses the file (CheckpointError),
    it is renamed ``<name>.refused`` (kept for inspection, never overwritten by new checkpoints)
    and the error is raised again saying where it went."""
    path = Path(path)
    try:
        return load(path)
    except FileNotFoundError:
        return None
    except CheckpointError as exc:
        try:
            aside = move_aside(path)
        except OSError:
            raise exc from None
        raise CheckpointError(f"{exc} (moved aside to {aside.name})") from None


def move_aside(path: Path | str, suffix: str = ".refused") -> Path:
    """Rename a refused file to ``<name><suffix>`` (kept for inspection); returns the new path."""
    path = Path(path)
    aside = path.with_name(path.name + suffix)
    os.replace(path, aside)
    return aside
