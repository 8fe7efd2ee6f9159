"""Every console script answers --help and -h: exit 0, usage text, no pybullet banner.

The scripts are read from every ros2_ws/src/*/setup.py, so a new one is tested without being
listed here. Each runs through its entry point (``module:function`` with argv[0] set to the
script's name), as the .venv/bin wrapper runs it, so an install older than the source does not
hide a change; one interpreter per script asks for --help and then -h (importing torch once,
not twice). All scripts run in parallel, once, and each answer is then a test of its own. A node executable's help must list every parameter (with its default) and every endpoint
of its package's interface.json, which tools/gen_interfaces.py --check keeps equal to what the
node declares (tests/test_interfaces_doc.py); and its ROS arguments still reach rclpy.
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "ros2_ws" / "src"
HANG_S = 120         # a hang detector, not a speed target: --help takes 1-4 s on an idle machine
BANNER = "pybullet build time"


def console_scripts() -> dict[str, str]:
    """script name -> ``module:function``, from every package's setup.py."""
    found: dict[str, str] = {}
    for setup in sorted(SRC.glob("*/setup.py")):
        found.update(re.findall(r'"(ctramp-[\w-]+) = ([\w.]+:\w+)"', setup.read_text()))
    return found


SCRIPTS = console_scripts()
FLAGS = ("--help", "-h")


def _run_python(code: str, *args: str, timeout: float = HANG_S) -> subprocess.CompletedProcess:
    try:
        return subprocess.run([sys.executable, "-c", code, *args], cwd=ROOT, capture_output=True, text=True,
                              timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        return subprocess.CompletedProcess(exc.cmd, returncode=None, stdout=str(exc.stdout or ""),
                                           stderr=f"still running after {timeout} s (help must not start anything)")


def _run(script: str, *args: str) -> subprocess.CompletedProcess:
    """The script with these arguments, through its entry point."""
    module, func = SCRIPTS[script].split(":")
    return _run_python(f"import sys; sys.argv[0] = {script!r}; from {module} import {func}; sys.exit({func}())",
                       *args)


ASK_EACH_FLAG = """
import sys
from {module} import {func}
for flag in {flags!r}:
    sys.argv = [{script!r}, flag]
    try:
        code = {func}()
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) or exc.code is None else 1
    print(f"\\n@@ {{flag}} exited {{code or 0}}", flush=True)
"""


def _ask_for_help(script: str) -> dict[str, subprocess.CompletedProcess]:
    """flag -> (exit code, what it printed) of the script asked for --help, then -h, in one interpreter."""
    module, func = SCRIPTS[script].split(":")
    proc = _run_python(ASK_EACH_FLAG.format(module=module, func=func, flags=FLAGS, script=script))
    parts = re.split(r"^@@ (\S+) exited (-?\d+)$", proc.stdout, flags=re.M)
    answers = {flag: subprocess.CompletedProcess(script, int(rc), text, proc.stderr)
               for text, flag, rc in zip(parts[0::3], parts[1::3], parts[2::3])}
    return {flag: answers.get(flag, subprocess.CompletedProcess(script, proc.returncode, proc.stdout, proc.stderr))
            for flag in FLAGS}


@pytest.fixture(scope="module")
def helps() -> dict[tuple[str, str], subprocess.CompletedProcess]:
    with ThreadPoolExecutor(max_workers=4) as pool:
        answers = dict(zip(SCRIPTS, pool.map(_ask_for_help, SCRIPTS)))
    return {(script, flag): answers[script][flag] for script in SCRIPTS for flag in FLAGS}


def test_the_workspace_has_its_console_scripts() -> None:
    """The discovery itself works: the node executables and a few tools are among them."""
    assert {"ctramp-sim", "ctramp-mapping", "ctramp-navigator", "ctramp-relay", "ctramp-inference",
            "ctramp-viewer", "ctramp-nav-eval", "ctramp-generate-dataset", "ctramp-train"} <= SCRIPTS.keys()


@pytest.mark.parametrize("flag", FLAGS)
@pytest.mark.parametrize("script", sorted(SCRIPTS))
def test_help_exits_0_with_usage_and_no_pybullet_banner(helps, script: str, flag: str) -> None:
    proc = helps[(script, flag)]
    assert proc.returncode == 0, f"{script} {flag}: exit {proc.returncode}\n{proc.stderr[-2000:]}"
    assert "usage:" in proc.stdout and script in proc.stdout, f"{script} {flag} printed no usage:\n{proc.stdout}"
    assert BANNER not in proc.stdout + proc.stderr, f"{script} {flag} printed pybullet's banner"


def _node_interfaces() -> list[tuple[str, dict]]:
    """(module, node record) of every node in the packages' generated interface.json files."""
    return [(module, node) for path in sorted(SRC.glob("*/*/interface.json"))
            for module, node in json.loads(path.read_text())["nodes"].items()]


NODES = _node_interfaces()


def test_every_node_package_has_an_interface_file() -> None:
    assert {module.split(".")[0] for module, _ in NODES} >= {
        "ctramp_sim", "ctramp_mapping", "ctramp_navigation", "ctramp_relay", "ctramp_inference", "ctramp_viewer"}


@pytest.mark.parametrize("module,node", NODES, ids=[m for m, _ in NODES])
def test_node_help_lists_its_parameters_and_endpoints(helps, module: str, node: dict) -> None:
    script = node["executable"] or "ctramp-viewer"      # the viewer node runs inside ctramp-viewer
    text = helps[(script, "--help")].stdout
    assert "--ros-args" in text
    for param in node["parameters"]:
        assert f"{param['name']} (default {param['default']}" in text, f"{script} --help lacks {param['name']}"
    for endpoint in node["endpoints"]:
        assert re.search(rf"^  {re.escape(endpoint['name'])} +{re.escape(endpoint['type'])}\b", text, re.M), \
            f"{script} --help lacks {endpoint['kind']} {endpoint['name']} ({endpoint['type']})"


def test_ros_arguments_still_reach_rclpy() -> None:
    """After --ros-args, `-h` is a parameter value, and a bad parameter is still refused (exit 2)."""
    proc = _run("ctramp-mapping", "--ros-args", "-p", "robot_id:=-h", "-p", "cells:=0")
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "cells" in proc.stderr and "usage:" not in proc.stdout
