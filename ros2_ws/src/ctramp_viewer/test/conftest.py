"""Fixtures of the viewer tests: the shipped models, a small pool, headless Chromium, a served URL.

Chromium is Debian's (/usr/bin/chromium, `make chromium` installs it), driven by Playwright's
Python client pointed at it (no `playwright install`). Where it is missing the browser tests
fail under CI=true (they are never skipped there) and are skipped elsewhere.
"""
from __future__ import annotations

import os
import re
import shutil
import time
from pathlib import Path
from typing import Iterator

import pytest

REPO_ROOT = Path(__file__).resolve().parents[4]
SHIPPED_MODELS = REPO_ROOT / "models"
CHROMIUM = Path(os.environ.get("CTRAMP_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
# CTRAMP_VIEWER_SCREENSHOTS=docs/img copies the screenshots there (the README's pictures)
SCREENSHOT_COPY_DIR = os.environ.get("CTRAMP_VIEWER_SCREENSHOTS")


@pytest.fixture(scope="session")
def pool_dir(tmp_path_factory) -> Path:
    from ctramp_viewer.pool_builder import build_pool

    out = tmp_path_factory.mktemp("viewer_pool")
    build_pool(out, n_maps=40, maps_per_env=2, seed=1_000_000)
    return out


@pytest.fixture(scope="session")
def engine(pool_dir: Path):
    """A RetrievalEngine on the shipped models and the small pool (built once per session)."""
    from ctramp_viewer.pool import load_pool
    from ctramp_viewer.retrieval_engine import RetrievalEngine

    # the embeddings cached in pool_dir also spare the retrieval page's server process the work
    return RetrievalEngine(SHIPPED_MODELS, load_pool(pool_dir, cells=128), num_threads=1, cache_dir=pool_dir)


@pytest.fixture
def browser_context(tmp_path: Path) -> Iterator:
    if not CHROMIUM.exists():
        message = f"{CHROMIUM} is missing: `make chromium` installs Debian's chromium"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(tmp_path / "chromium-profile"), executable_path=str(CHROMIUM), headless=True,
            args=CHROMIUM_ARGS, viewport={"width": 1300, "height": 1000})
        try:
            yield context
        finally:
            context.close()


def _save_screenshot(page, tmp_path: Path, name: str) -> Path:
    """Full-page PNG under the test's tmp dir (and copied for the README when asked)."""
    path = tmp_path / name
    page.screenshot(path=str(path), full_page=True)
    if SCREENSHOT_COPY_DIR:
        target = REPO_ROOT / SCREENSHOT_COPY_DIR
        target.mkdir(parents=True, exist_ok=True)
        shutil.copy(path, target / name)
    return path


def _wait_for_url(proc, timeout_s: float = 60.0) -> str:
    """The URL a ctramp-viewer child prints once it serves (it was started with --port 0)."""
    deadline = time.monotonic() + timeout_s
    pattern = re.compile(r"page on (http://\S+)")
    while time.monotonic() < deadline:
        text = Path(proc.log_path).read_text(errors="replace")
        m = pattern.search(text)
        if m:
            return m.group(1)
        if proc.poll() is not None:
            raise AssertionError(f"ctramp-viewer exited with {proc.returncode}:\n{text[-3000:]}")
        time.sleep(0.05)
    raise AssertionError(f"ctramp-viewer printed no URL in {timeout_s} s:\n{Path(proc.log_path).read_text()[-3000:]}")


@pytest.fixture
def save_shot(tmp_path: Path):
    """save_shot(page, name) -> path of the full-page screenshot."""
    return lambda page, name: _save_screenshot(page, tmp_path, name)


@pytest.fixture
def viewer_url():
    """viewer_url(proc) -> the URL the spawned ctramp-viewer serves."""
    return _wait_for_url
