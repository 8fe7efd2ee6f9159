"""tools/fuzz_topics.py, short: a 2-robot stack (tiny models) survives a few malformed messages
of every case on every subscribed topic, and every node still publishes afterwards."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[1]


def test_short_fuzz_passes(tiny_models: Path, tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "fuzz_topics.py"), "--robots", "2", "--per-case", "2",
         "--max-s", "15", "--check-s", "60", "--startup-s", "120",
         f"--stack-arg=--model-dir={tiny_models}"],
        capture_output=True, text=True, cwd=ROOT, timeout=400)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-6000:]
    total = int(re.search(r"fuzz: (\d+) malformed messages on (\d+) topics", out)[1])
    topics = re.findall(r"^  (/\S+): \d+ \|", out, flags=re.M)
    # Every subscribed data topic of a 2-robot stack got its cases (/world/ground_truth only when
    # the fuzzer saw it before the navigators unsubscribed: they drop it once they have waypoints).
    for want in ("/robot1/points", "/robot1/odom", "/robot2/peer_trajectories", "/robot1/trajectory",
                 "/robot1/elevation_map", "/robot1/obstacles", "/robot1/working_obstacles", "/robot1/cmd_vel",
                 "/relay/resync"):
        assert want in topics, (want, topics)
    assert total >= 2 * 180 and "no cases for" not in out
    assert "tracebacks 0, exits/restarts 0" in out and "NOT rate-limited" not in out
