"""docs/interfaces.md lists every parameter every node declares (generated, then checked here)."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_parameter_tables_are_current():
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "gen_interfaces.py"), "--check"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr[-2000:]
