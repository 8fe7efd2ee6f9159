"""Package boundaries: real-robot nodes run without the simulator, and no module imports form a cycle.

- Every node outside ctramp_sim (mapping, navigator, relay, inference) and the tools import in a
  fresh interpreter without pulling in pybullet; the relay, navigator and mapping nodes also
  without torch. So a real-robot deployment needs neither the simulator nor (for those) the models.
- The import graph of every ctramp package has no cycle, counting imports inside functions too
  (a lazy import only hides a cycle, it does not remove it).
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "ros2_ws" / "src"

NODE_MODULES = {
    "ctramp_mapping.mapping_node": ("pybullet", "torch"),
    "ctramp_navigation.navigator_node": ("pybullet", "torch"),
    "ctramp_relay.relay_node": ("pybullet", "torch"),
    "ctramp_inference.inference_node": ("pybullet",),
    "ctramp_tools.recorder": ("pybullet", "torch"),
    "ctramp_tools.player": ("pybullet", "torch"),
    "ctramp_tools.topic_cli": ("pybullet", "torch"),
    "ctramp_tools.bag_reindex": ("pybullet", "torch", "rclpy"),
}


@pytest.mark.parametrize("module", sorted(NODE_MODULES))
def test_node_imports_without_simulator(module: str) -> None:
    forbidden = NODE_MODULES[module]
    code = (f"import importlib, sys; importlib.import_module({module!r}); "
            f"print(','.join(m for m in {forbidden!r} if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    loaded = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""
    assert loaded == "", f"importing {module} loaded {loaded}"


def _module_name(path: Path) -> str:
    rel = path.relative_to(path.parents[len(path.relative_to(SRC).parts) - 2])
    parts = list(rel.with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path, package_modules: set[str], this: str) -> set[str]:
    """Project modules imported anywhere in the file."""
    tree = ast.parse(path.read_text(encoding="utf8"))
    out: set[str] = set()
    pkg = this if path.name == "__init__.py" else this.rpartition(".")[0]
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        for name in names:
            while name and name not in package_modules:
                name = name.rpartition(".")[0]
            if name and name != this:
                out.add(name)
    return out


def test_no_import_cycles() -> None:
    files = [p for p in SRC.glob("ctramp_*/ctramp_*/**/*.py")]
    files += list((ROOT / "ctramp_stack").glob("*.py"))
    names = {}
    for f in files:
        if f.is_relative_to(SRC):
            names[f] = _module_name(f)
        else:
            names[f] = "ctramp_stack" if f.name == "__init__.py" else f"ctramp_stack.{f.stem}"
    modules = set(names.values())
    graph = {names[f]: _imports(f, modules, names[f]) for f in files}
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert len(graph) > 50, f"found only {len(graph)} modules; the scan is broken"
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)
