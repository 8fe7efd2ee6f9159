"""Paths as commands and committed results show them: relative where they lie under a base
directory (as a user would type them), so no home or machine directories end up in reports."""
from __future__ import annotations

import os
from pathlib import Path


def shown_path(path: str | Path, base: str | Path | None = None) -> str:
    """``path`` relative to ``base`` (default: the working directory) when it lies under it, else as given."""
    base = Path.cwd() if base is None else Path(base)
    try:
        if Path(path).resolve().is_relative_to(base.resolve()):
            return os.path.relpath(Path(path).resolve(), base.resolve())
    except (OSError, ValueError):
        pass
    return str(path)
