"""Fast DDS shared-memory segments that killed processes left in /dev/shm, found and removed.

Fast DDS (the middleware under rclpy here) gives each participant a shared-memory segment
``/dev/shm/fastrtps_<16 hex>`` and a lock file ``fastrtps_<16 hex>_el``, which the process holds
(flock) while it lives. A process killed by a signal never removes them, for example by the
supervisor's SIGKILL or by a crash-recovery test. They stay, about half a megabyte each, until the
machine reboots. Fast DDS's ``fastdds shm clean`` removes such zombies, but ros2cli and the
fastdds tool are not in the PyPI wheels, so this module does the same for segments.

A segment counts as a zombie only if its lock file can be locked, so its owner is dead, and the
lock file is older than ``min_age_s``. A participant that has just created its files and not yet
locked them is left alone. Port files (``fastrtps_port<n>``, ``sem.fastrtps_port<n>_mutex``) are
shared by every participant of a domain and are left to Fast DDS, which reuses them.
"""
from __future__ import annotations

import fcntl
import os
import re
import time
from pathlib import Path

SHM_DIR = Path("/dev/shm")
SEGMENT = re.compile(r"fastrtps_[0-9a-f]{16}")
LOCK_SUFFIX = "_el"


def _owner_alive(lock_file: Path) -> bool:
    """Whether a process holds the flock on lock_file (True also when it cannot be checked)."""
    try:
        fd = os.open(lock_file, os.O_RDONLY)
    except OSError:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:   # BlockingIOError: held by a live participant
        return True
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def zombie_segments(shm_dir: Path = SHM_DIR, min_age_s: float = 10.0) -> list[Path]:
    """The lock files of segments whose owner is dead, oldest first."""
    now = time.time()
    found = []
    for lock in shm_dir.glob(f"fastrtps_*{LOCK_SUFFIX}"):
        if not SEGMENT.fullmatch(lock.name[: -len(LOCK_SUFFIX)]):
            continue
        try:
            age_s = now - lock.stat().st_mtime
        except OSError:
            continue
        if age_s >= min_age_s and not _owner_alive(lock):
            found.append((age_s, lock))
    return [lock for _, lock in sorted(found, reverse=True)]


def remove_zombie_segments(shm_dir: Path = SHM_DIR, min_age_s: float = 10.0) -> int:
    """Remove every zombie segment (the segment and its lock file); how many segments went."""
    removed = 0
    for lock in zombie_segments(shm_dir, min_age_s):
        segment = lock.with_name(lock.name[: -len(LOCK_SUFFIX)])
        for path in (segment, lock):
            try:
                path.unlink()
            except FileNotFoundError:
                pass
            except OSError:
                break
        else:
            removed += 1
    return removed
