"""benchmarks/bench_stack.py --against: the older commit runs from its own temporary worktree,
and processes started with package_path(worktree) import that worktree's packages, not this
checkout's (editable installs in .venv point here, so this is what makes the comparison real)."""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _bench():
    spec = importlib.util.spec_from_file_location("bench_stack", ROOT / "benchmarks" / "bench_stack.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_against_worktree_runs_its_own_code() -> None:
    bench = _bench()
    with bench.worktree("HEAD~1") as tree:
        assert (tree / "run_stack.py").is_file()
        code = ("import ctramp_sim, ctramp_common.node_runtime as r, ctramp_stack.supervisor as s; "
                "print(ctramp_sim.__file__); print(r.__file__); print(s.__file__)")
        out = subprocess.run([sys.executable, "-c", code], env={"PYTHONPATH": bench.package_path(tree), "PATH": ""},
                             cwd=tree, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr[-2000:]
        files = out.stdout.split()
        assert len(files) == 3 and all(f.startswith(str(tree)) for f in files), (tree, files)
    assert not tree.exists()
    listed = subprocess.run(["git", "-C", str(ROOT), "worktree", "list"], capture_output=True, text=True).stdout
    assert str(tree) not in listed
