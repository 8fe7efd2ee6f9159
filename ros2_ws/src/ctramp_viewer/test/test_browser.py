"""The two pages in a real browser: headless Debian Chromium driven by Playwright.

- Live: a synthetic stack (ctramp_viewer.demo_publisher: robot1 publishes maps, robot2 none)
  and ctramp-viewer as separate processes; the page loads, robot1's map image appears and
  changes, robot2's panel says it has no map, each node's /diagnostics level shows as a badge,
  malformed websocket messages are dropped while the page keeps updating, and the viewer stops
  cleanly on SIGINT.
- Retrieval: a stroke drawn with synthetic mouse events gives k results and the what-if panels;
  a click (one point) and a stroke leaving the canvas give clear messages.
Screenshots: live.png, retrieval.png under the test's tmp dir (CTRAMP_VIEWER_SCREENSHOTS=docs/img
also copies them there).
"""
from __future__ import annotations

import math
import signal
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros
REPO_ROOT = Path(__file__).resolve().parents[4]


def test_live_page_shows_maps_that_change(spawn, browser_context, save_shot, viewer_url) -> None:
    spawn(["python", "-m", "ctramp_viewer.demo_publisher", "--robots", "2", "--rate", "2",
           "--no-map-for", "robot2"], name="demo")
    viewer = spawn(["python", "-m", "ctramp_viewer.cli", "--port", "0"], name="viewer")
    url = viewer_url(viewer)
    assert url.startswith("http://127.0.0.1:")            # localhost by default
    page = browser_context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    img = page.locator("#map-robot1")
    img.wait_for(state="visible", timeout=30_000)
    first = int(img.get_attribute("data-version"))
    assert img.get_attribute("src").startswith("data:image/png;base64,")
    page.wait_for_function(f"Number(document.querySelector('#map-robot1').dataset.version) > {first}",
                           timeout=10_000)
    empty = page.locator("#empty-robot2")
    assert empty.is_visible() and "no" in empty.inner_text() and "yet" in empty.inner_text()
    page.wait_for_function("document.querySelectorAll('#links tbody tr').length === 2", timeout=10_000)
    # each node's /diagnostics level as a badge: the demo's mapping statuses and the viewer's own
    page.wait_for_function("document.querySelector('#health .badge[data-node=\"/viewer: viewer\"]')", timeout=10_000)
    level = "document.querySelector('#health .badge[data-node=\"/{}/elevation_mapping: mapping\"]').dataset.level"
    assert page.evaluate(level.format("robot1")) == "OK" and page.evaluate(level.format("robot2")) == "WARN"
    page.wait_for_timeout(600)                            # let the overlay and plots draw once more
    save_shot(page, "live.png")

    # malformed messages from a second socket: dropped and logged, the page keeps updating
    page.evaluate("""() => new Promise(done => {
        const ws = new WebSocket('ws://' + location.host + '/ws');
        ws.onopen = () => { for (const m of ['{', '[]', '{"type":"select","robot":"robot1","layer":"x"}',
                                             '{"type":"ping","t":"soon"}']) ws.send(m);
                            setTimeout(() => { ws.close(); done(); }, 300); };
    })""")
    now = int(img.get_attribute("data-version"))
    page.wait_for_function(f"Number(document.querySelector('#map-robot1').dataset.version) > {now}",
                           timeout=10_000)
    page.select_option("#layer-robot1", "obstacles")
    page.wait_for_function("document.querySelector('#map-robot1').dataset.layer === 'obstacles'", timeout=10_000)
    assert not errors, errors
    assert viewer.poll() is None
    viewer.send_signal(signal.SIGINT)
    assert viewer.wait(timeout=10) == 0
    log = Path(viewer.log_path).read_text()
    assert "dropped a websocket message" in log and "Traceback" not in log


def test_retrieval_page_draw_and_bad_strokes(spawn, browser_context, save_shot, viewer_url, pool_dir,
                                             engine) -> None:  # engine: fills pool_dir's embedding cache
    proc = spawn(["python", "-m", "ctramp_viewer.cli", "--retrieval", "--port", "0", "--k", "10",
                  "--model-dir", str(REPO_ROOT / "models"), "--data", str(pool_dir)], name="retrieval")
    page = browser_context.new_page()
    page.goto(viewer_url(proc))
    page.wait_for_function("window.ctrampRetrieval && window.ctrampRetrieval.ready", timeout=30_000)
    box = page.locator("#draw").bounding_box()
    x0, y0 = box["x"], box["y"]
    page.mouse.move(x0 + 60, y0 + 400)
    page.mouse.down()
    for k in range(30):
        t = k / 29
        page.mouse.move(x0 + 60 + 330 * t, y0 + 400 - 250 * t + 60 * math.sin(6 * t))
    page.mouse.up()
    page.wait_for_function("window.ctrampRetrieval.results === 10", timeout=20_000)
    assert page.locator("#results .card").count() == 10
    page.locator("#whatif figure").nth(3).wait_for(timeout=20_000)  # observer + three methods
    assert "10 maps retrieved" in page.inner_text("#message")
    save_shot(page, "retrieval.png")

    page.mouse.click(x0 + 100, y0 + 100)                   # a single point
    page.wait_for_function("document.querySelector('#message').classList.contains('error')", timeout=10_000)
    assert "at least 2" in page.inner_text("#message")
    assert page.locator("#results .card").count() == 0

    page.locator("#clear").click()
    page.mouse.move(x0 + 400, y0 + 100)                    # a stroke that leaves the square
    page.mouse.down()
    for dx in (20, 60, 120, 160):
        page.mouse.move(x0 + 400 + dx, y0 + 100)
    page.mouse.up()
    page.wait_for_function("document.querySelector('#message').classList.contains('error')", timeout=10_000)
    assert "leaves the 30 m x 30 m canvas" in page.inner_text("#message")
    assert proc.poll() is None
