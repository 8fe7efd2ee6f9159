"""docs/interfaces.md lists every parameter, publisher, subscription (with QoS) and service every node
creates (generated, then checked here), and its hand-written Topics/Services tables agree."""
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_parameter_tables_are_current():
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "gen_interfaces.py"), "--check"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr[-2000:]


PROFILE_WORDS = {"MAP_QOS": "latched", "SENSOR_QOS": "sensor data", "ODOM_QOS": "odom",
                 "PEER_QOS": "peer", "STATUS_QOS": "status", "TF_QOS": "tf", "TF_STATIC_QOS": "tf static",
                 "DIAGNOSTICS_QOS": "diagnostics", None: "default"}


def _rows(text: str, begin: str, end: str | None = None) -> list[list[str]]:
    body = text.split(begin, 1)[1]
    body = body.split(end, 1)[0] if end else body.split("\n## ", 1)[0]
    return [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in body.splitlines() if line.startswith("| ") and not line.startswith("| endpoint")]


def _generic(name: str) -> str:
    name = name.strip("`")
    name = name if name.startswith("/") else f"/robotN/{name}"
    return re.sub(r"^/robot\d+/", "/robotN/", name)


def test_topic_and_service_tables_agree_with_the_generated_endpoints():
    """Every publisher the nodes create is in the hand-written Topics table with the QoS it is
    published with; every service is in the Services table."""
    text = (ROOT / "docs" / "interfaces.md").read_text()
    generated = _rows(text, "<!-- ENDPOINTS:BEGIN", "<!-- ENDPOINTS:END")
    topics = {row[0].strip("`"): row for row in _rows(text, "## Topics") if row[0].startswith("`")}
    services = {row[0].strip("`") for row in _rows(text, "## Services") if row[0].startswith("`")}
    assert generated and topics and services
    for kind, name, _type, qos in generated:
        topic = _generic(name)
        if kind == "service":
            assert topic in services, f"service {topic} missing from the Services table"
            continue
        if kind != "publishes":
            continue
        assert topic in topics, f"{topic} is published but missing from the Topics table"
        label = re.search(r"\((\w+_QOS)\)", qos)
        word = PROFILE_WORDS[label.group(1) if label else None]
        assert topics[topic][2].startswith(word), f"{topic}: published {qos}, documented {topics[topic][2]!r}"
