"""The web app in-process (Starlette's TestClient): websocket protocol, bad input, retrieval API."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from ctramp_inference.models.ensemble import METHODS
import pytest
from fastapi.testclient import TestClient

from ctramp_viewer.server import LiveHub, WebServer, create_app
from ctramp_viewer.state import ViewerState


def receive_until(ws, pred, limit: int = 50) -> dict:
    for _ in range(limit):
        msg = json.loads(ws.receive_text())
        if pred(msg):
            return msg
    raise AssertionError("expected message never came")


@pytest.fixture
def live():
    state = ViewerState()
    state.add_robot("robot1")
    state.add_robot("robot2")  # never gets a map
    logs: list[str] = []
    hub = LiveHub(state, update_rate_hz=50.0, log=logs.append)
    with TestClient(create_app(hub=hub)) as client:
        yield state, client, logs


def test_pages_and_state(live) -> None:
    _, client, _ = live
    assert "CTrAMP-ROS live viewer" in client.get("/").text
    assert client.get("/static/live.js").status_code == 200
    assert client.get("/api/state").json()["robots"]["robot2"]["has_map"] is False
    assert client.get("/healthz").json() == {"ok": True, "live": True, "retrieval": False}
    assert client.get("/retrieval").status_code == 404  # no engine in live mode


def test_websocket_pushes_maps_and_survives_malformed_messages(live) -> None:
    state, client, logs = live
    with client.websocket_connect("/ws") as ws:
        hello = json.loads(ws.receive_text())
        assert hello["type"] == "hello" and "obstacles" in hello["layers"]
        first = receive_until(ws, lambda m: m["type"] == "map" and m["robot"] == "robot2")
        assert first["image"] is None                       # no map yet: said so, no crash
        e = np.full((16, 16), np.nan, np.float32)
        e[:8] = 0.3
        state.set_elevation("robot1", e, 0.5, (0.0, 0.0), 42.0)
        m = receive_until(ws, lambda m: m["type"] == "map" and m["robot"] == "robot1" and m["image"])
        assert m["layer"] == "working" and m["stamp_s"] == 42.0 and m["image"].startswith("data:image/png")
        for bad in ("{", '{"type": "select", "robot": "robot1", "layer": "lidar"}', "[1]", "x" * 10000):
            ws.send_text(bad)
            err = receive_until(ws, lambda m: m["type"] == "error")
            assert "dropped" in err["message"]
        ws.send_bytes(b"\x00")
        receive_until(ws, lambda m: m["type"] == "error")
        ws.send_text(json.dumps({"type": "ping", "t": 7}))
        assert receive_until(ws, lambda m: m["type"] == "pong")["t"] == 7
        ws.send_text(json.dumps({"type": "select", "robot": "robot1", "layer": "obstacles"}))
        m = receive_until(ws, lambda m: m["type"] == "map" and m["layer"] == "obstacles")
        assert m["image"] is None                           # no obstacle layer yet
        state.set_obstacles("robot1", np.zeros((16, 16), np.int8), "mapping")
        m = receive_until(ws, lambda m: m["type"] == "map" and m["layer"] == "obstacles" and m["image"])
    assert logs and logs[0].startswith("dropped a websocket message")
    assert len(logs) < 6                                    # rate-limited: not one line per message


@pytest.fixture(scope="module")
def retrieval_client(engine):
    with TestClient(create_app(engine=engine, default_k=5)) as client:
        yield client


def test_retrieval_api(retrieval_client) -> None:
    c = retrieval_client
    assert "draw a trajectory" in c.get("/").text.lower()
    info = c.get("/api/pool").json()
    assert info["size"] == 40 and info["k"] == 5 and info["size_m"] == 30.0
    answer = c.post("/api/retrieve", json={"points": [[3, 3], [12, 20], [25, 5]]}).json()
    assert answer["k"] == 5 and len(answer["results"]) == 5
    whatif = c.post("/api/whatif", json={"points": [[3, 3], [12, 20]], "observer_index": 2}).json()
    assert len(whatif["panels"]) == len(METHODS)
    assert c.get("/api/pool/0.png").content[:4] == b"\x89PNG"
    assert c.get("/api/pool/999.png").status_code == 404


@pytest.mark.parametrize("body, text", [
    ({"points": [[3, 3]]}, "at least 2"),
    ({"points": [[3, 3], [40, 3]]}, "leaves the 30 m x 30 m canvas"),
    ({"points": [[3, 3], [4, 4]], "k": 0}, "k must be"),
    ({"nothing": 1}, "list of"),
])
def test_retrieval_api_bad_strokes(retrieval_client, body, text) -> None:
    r = retrieval_client.post("/api/retrieve", json=body)
    assert r.status_code == 400 and text in r.json()["error"]


def test_retrieval_api_bad_requests(retrieval_client) -> None:
    r = retrieval_client.post("/api/retrieve", content=b"not json", headers={"Content-Type": "application/json"})
    assert r.status_code == 400 and "JSON object" in r.json()["error"]
    r = retrieval_client.post("/api/whatif", json={"points": [[1, 1], [2, 2]], "observer_index": 40})
    assert r.status_code == 400 and "observer_index" in r.json()["error"]


def test_web_server_binds_localhost_and_reports_a_busy_port() -> None:
    server = WebServer(create_app(hub=LiveHub(ViewerState())), port=0)
    try:
        assert server.host == "127.0.0.1" and server.url.startswith("http://127.0.0.1:")
        with pytest.raises(ValueError, match="cannot serve on 127.0.0.1"):
            WebServer(create_app(hub=LiveHub(ViewerState())), port=server.port)
        server.start()
        import urllib.request
        assert json.loads(urllib.request.urlopen(server.url + "healthz", timeout=5).read())["ok"]
    finally:
        server.stop()


def test_live_viewer_imports_neither_torch_nor_pybullet() -> None:
    code = ("import sys, ctramp_viewer.cli, ctramp_viewer.viewer_node, ctramp_viewer.server; "
            "print(','.join(m for m in ('torch', 'pybullet') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == ""


def test_updates_at_the_update_rate_are_never_held_back() -> None:
    """Regression: a strict 1 / rate limit locked onto a lag of up to one period (~450 ms at 2 Hz)
    when maps came at exactly the update rate, and a map + prediction pair cost a period."""
    import asyncio
    import time

    class FakeSocket:
        def __init__(self) -> None:
            self.sent: list[tuple[float, dict]] = []

        async def send_text(self, text: str) -> None:
            self.sent.append((time.monotonic(), json.loads(text)))

    async def scenario() -> list[float]:
        state = ViewerState()
        hub = LiveHub(state, update_rate_hz=4.0)
        from ctramp_viewer.server import Client

        ws = FakeSocket()
        hub.clients.add(Client(ws))  # type: ignore[arg-type]
        task = asyncio.create_task(hub.run())
        await asyncio.sleep(0.05)
        e = np.zeros((8, 8), np.float32)
        lags = []
        for k in range(12):                        # map + prediction together, at exactly 4 Hz
            t = time.monotonic()
            state.set_elevation("robot1", e, 0.5, (0.0, 0.0), float(k))
            state.set_prediction("robot1", e, None, float(k))
            await asyncio.sleep(0.25)
            sent = [s for s, m in ws.sent if m["type"] == "map" and m["stamp_s"] == float(k)]
            lags.append(sent[0] - t if sent else float("inf"))
        task.cancel()
        return lags

    lags = asyncio.run(scenario())
    assert sorted(lags)[len(lags) // 2] < 0.1, lags  # the old limiter: about 0.25 s, one period
