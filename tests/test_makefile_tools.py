"""`make check-tools` installs the Debian packages a fresh machine lacks (cmake, build-essential,
python3-venv) with apt-get, names them where it cannot, and passes when everything is there."""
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


def _fake_bin(tmp_path: Path, uid: str, with_sudo: bool) -> tuple[Path, Path]:
    """A PATH with only fake apt-get / id (/ sudo) that log what they were asked to do."""
    bindir, log = tmp_path / "fakebin", tmp_path / "calls.log"
    bindir.mkdir()
    scripts = {"apt-get": f'echo "apt-get $*" >> {log}', "id": f"echo {uid}"}
    if with_sudo:
        scripts["sudo"] = f'echo "sudo" >> {log}; "$@"'
    for name, body in scripts.items():
        path = bindir / name
        path.write_text(f"#!/bin/sh\n{body}\n")
        path.chmod(0o755)
    return bindir, log


@pytest.mark.parametrize("uid,with_sudo", [("0", False), ("1000", True)])
def test_missing_tools_are_installed_with_apt_get(tmp_path, uid, with_sudo):
    bindir, log = _fake_bin(tmp_path, uid, with_sudo)
    proc = _check(str(bindir), "/bin/false")
    calls = log.read_text().splitlines()
    assert "apt-get install -y -q cmake build-essential python3-venv" in calls, proc.stdout
    assert ("sudo" in calls) == with_sudo
    # the fakes install nothing, so the re-check still fails and names what to run
    assert proc.returncode != 0
    assert "sudo apt-get install cmake build-essential python3-venv" in proc.stdout


def test_install_tools_0_only_names_them(tmp_path):
    bindir, log = _fake_bin(tmp_path, "0", False)
    proc = subprocess.run([MAKE, "-s", "-C", str(ROOT), "check-tools", "PYTHON=/bin/false", "INSTALL_TOOLS=0"],
                          env={**os.environ, "PATH": str(bindir)}, capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and not log.exists()
    assert "sudo apt-get install cmake build-essential python3-venv" in proc.stdout
