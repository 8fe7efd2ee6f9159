"""What machine a number came from: every benchmark, model card and report quotes the CPU model."""
from __future__ import annotations

import platform
from pathlib import Path


def cpu_model() -> str:
    """The first 'model name' of /proc/cpuinfo (as `grep -m1 'model name' /proc/cpuinfo`), else
    platform.processor(), else 'unknown'."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"
