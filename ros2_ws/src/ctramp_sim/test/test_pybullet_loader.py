"""pybullet loads on first use only, and its start-up banner goes to the log, not stdout/stderr.

Each case runs in a fresh interpreter: pybullet prints its banner once per process, at import.
"""
from __future__ import annotations

import subprocess
import sys

BANNER = "pybullet build time"


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_importing_the_sim_modules_does_not_load_pybullet() -> None:
    proc = _python("import sys, ctramp_sim.world, ctramp_sim.sim_config, ctramp_sim.sim_node; "
                   "print('pybullet' in sys.modules)")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"
    assert BANNER not in proc.stdout + proc.stderr


def test_first_use_loads_pybullet_and_logs_the_banner_instead_of_printing_it() -> None:
    proc = _python(
        "import logging, sys\n"
        "records = []\n"
        "logging.getLogger('ctramp_sim.pybullet').addHandler(logging.Handler())\n"
        "logging.getLogger('ctramp_sim.pybullet').handlers[0].emit = records.append\n"
        "logging.getLogger('ctramp_sim.pybullet').setLevel(logging.DEBUG)\n"
        "from ctramp_sim.pybullet_loader import banner, pb\n"
        "client = pb.connect(pb.DIRECT)\n"
        "pb.disconnect(client)\n"
        "print('loaded', 'pybullet' in sys.modules, pb.connect is sys.modules['pybullet'].connect)\n"
        "print('logged', [r.getMessage() for r in records] == [banner()], banner().startswith('pybullet build'))\n")
    assert proc.returncode == 0, proc.stderr
    assert BANNER not in proc.stdout + proc.stderr, "the banner reached the terminal"
    assert proc.stdout.splitlines() == ["loaded True True", "logged True True"]
