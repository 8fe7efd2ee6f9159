"""The product speaks to its users: no work-log words in any file of the repository.

A figure, a target or a decision is named by what a user can look up (a date, a commit, a model
version, a target's name), never by a numbered round of work or a tracker number. This test reads
every file git knows of (tracked, plus new files not ignored), skips binary files and the raw
run logs under results/ (``*.jsonl``), and fails naming each file:line that matches WORK_LOG.

The pattern is assembled from pieces, so this file's own source never matches it.
"""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_ROUND = "sess" + "ion"
_TRACKER = "iss" + "ue"
WORK_LOG = re.compile(
    rf"\b(this|last|next|earlier) {_ROUND}\b|\b{_ROUND}s? [0-9]+|\b{_TRACKER} [0-9]+", re.IGNORECASE)
BINARY_PROBE_BYTES = 8000          # git's own heuristic: a NUL in the first 8000 bytes means binary


def _skipped(path: str) -> bool:
    return path.startswith("results/") and path.endswith(".jsonl")


def repository_files() -> list[str]:
    """Paths relative to ROOT that git tracks or would add (untracked and not ignored)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                             cwd=ROOT, capture_output=True, timeout=60, check=True).stdout
    except (OSError, subprocess.SubprocessError) as exc:
        pytest.skip(f"git ls-files did not run here ({exc}); this check needs a git checkout")
    return sorted({p for p in out.decode("utf-8", "surrogateescape").split("\0") if p and not _skipped(p)})


def work_log_lines(text: str) -> list[tuple[int, str]]:
    """(line number, the matched words) for every match of WORK_LOG in text."""
    return [(number, m.group(0)) for number, line in enumerate(text.splitlines(), 1)
            for m in WORK_LOG.finditer(line)]


def read_text(path: Path) -> str | None:
    """The file's text, or None for a binary file or one that is gone (deleted, not yet staged)."""
    try:
        with path.open("rb") as f:
            head = f.read(BINARY_PROBE_BYTES)
            if b"\0" in head:
                return None
            data = head + f.read()
    except (FileNotFoundError, IsADirectoryError):
        return None
    return data.decode("utf-8", errors="replace")


def test_the_pattern_finds_work_log_words_and_nothing_else():
    bad = [f"Results, {_ROUND} 6", f"tried in {_ROUND}s 4-6", f"as in this {_ROUND}.",
           f"Last {_ROUND}'s machine", f"({_TRACKER} 13, section Targets)", f"{_TRACKER.title()} 17 targets"]
    for text in bad:
        assert work_log_lines(text), text
    fine = [f"subprocess.Popen(..., start_new_{_ROUND}=True)", f'@pytest.fixture(scope="{_ROUND}")',
            "Results, 2026-12-16 18:10 UTC (commit 9be177f)", "the acceptance targets (docs/targets.md)",
            f"a {_TRACKER} with 13 parts"]
    for text in fine:
        assert not work_log_lines(text), text
    assert work_log_lines(f"ok\nstill ok\nsee {_TRACKER} 8 here") == [(3, f"{_TRACKER} 8")]


def test_no_work_log_words_in_the_repository():
    files = repository_files()
    assert "tests/test_product_wording.py" in files, "git ls-files did not list the repository's files"
    found = []
    for rel in files:
        text = read_text(ROOT / rel)
        if text is not None:
            found += [f"{rel}:{number}: {words!r}" for number, words in work_log_lines(text)]
    assert not found, (
        f"{len(found)} line(s) name a round of work or a tracker number; say what the thing is instead "
        "(a date, a commit, a model version, a target's name):\n" + "\n".join(found))
