"""`make check-tools` names the Debian packages a fresh machine lacks (cmake, build-essential,
python3-venv) and passes when everything is there."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MAKE = shutil.which("make")
pytestmark = pytest.mark.skipif(MAKE is None, reason="no make")


def _check(path: str, python: str) -> subprocess.CompletedProcess:
    return subprocess.run([MAKE, "-s", "-C", str(ROOT), "check-tools", f"PYTHON={python}"],
                          env={**os.environ, "PATH": path}, capture_output=True, text=True, timeout=60)


def test_missing_tools_are_named_with_their_debian_packages(tmp_path):
    empty = tmp_path / "bin"
    empty.mkdir()
    proc = _check(str(empty), "/bin/false")               # no cmake, no compiler, a python without venv
    assert proc.returncode != 0
    assert "sudo apt-get install cmake build-essential python3-venv" in proc.stdout


@pytest.mark.skipif(not (shutil.which("cmake") and shutil.which("cc") and shutil.which("c++")),
                    reason="this machine lacks a build tool")
def test_complete_machine_passes():
    proc = _check(os.environ["PATH"], sys.executable)
    assert proc.returncode == 0, proc.stdout + proc.stderr
