"""Every command in the README's code blocks names something that exists.

A line's program is one of: a project console script under `.venv/bin/` (from the workspace's
setup.py files), a tool the venv itself provides (python, pip, torchrun, ray), a target of the
Makefile (`make run`), a tool of a full ROS 2 install (`ros2`), or a file of the repository.
Arguments that name repository files (scripts, configs, benchmarks) must exist too; paths under
the output folders (runs/, data/, logs/) are what the commands create, and are not checked.
A failure names the README line.
"""
from __future__ import annotations

import re
import shlex
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VENV_TOOLS = {"python", "python3", "pip", "torchrun", "ray"}
EXTERNAL_TOOLS = {"ros2"}          # a full ROS 2 Jazzy install's CLI (docs say so where used)
OUTPUT_DIRS = ("runs/", "data/", "logs/", "/")
FILE_SUFFIXES = (".py", ".sh", ".yaml", ".yml", ".json", ".txt", ".md")


def console_scripts(root: Path = ROOT) -> set[str]:
    pattern = re.compile(r'"(ctramp-[\w-]+) = [\w.]+:\w+"')
    return {name for setup in (root / "ros2_ws" / "src").glob("*/setup.py")
            for name in pattern.findall(setup.read_text())}


def make_targets(root: Path = ROOT) -> set[str]:
    return set(re.findall(r"^([\w.-]+):", (root / "Makefile").read_text(), flags=re.M))


def code_lines(text: str) -> list[tuple[int, str]]:
    """(line number, text) of every line inside a fenced bash/sh code block."""
    out, fence = [], None
    for number, line in enumerate(text.splitlines(), start=1):
        if line.startswith("```"):
            fence = None if fence is not None else line[3:].strip()
            continue
        if fence in ("bash", "sh", "") and line.strip():
            out.append((number, line))
    return out


def _is_repo_path(arg: str) -> bool:
    return ("/" in arg or arg.endswith(FILE_SUFFIXES)) and not arg.startswith(("-", "http")) \
        and arg.endswith(FILE_SUFFIXES) and not arg.startswith(OUTPUT_DIRS)


def problems(text: str, root: Path = ROOT) -> list[str]:
    """One message per README code line that names a missing script, target or file."""
    scripts, targets, found = console_scripts(root), make_targets(root), []
    for number, line in code_lines(text):
        try:
            argv = shlex.split(line, comments=True)
        except ValueError as exc:
            found.append(f"README.md:{number}: cannot parse {line!r}: {exc}")
            continue
        while argv and re.fullmatch(r"[A-Z_][A-Z0-9_]*=\S*", argv[0]):
            argv = argv[1:]                         # VAR=value prefixes
        if not argv:
            continue
        prog, args = argv[0], argv[1:]
        name = Path(prog).name
        if prog.startswith(".venv/bin/"):
            ok = name in scripts or name in VENV_TOOLS
            what = "console script"
        elif prog == "make":
            bad = [a for a in args if "=" not in a and not a.startswith("-") and a not in targets]
            ok, what = not bad, f"Makefile target {' '.join(bad)}"
        elif prog in EXTERNAL_TOOLS:
            ok, what = True, ""
        else:
            ok, what = (root / prog).exists(), "file"
        if not ok:
            found.append(f"README.md:{number}: no {what} {prog!r}: {line.strip()}")
            continue
        for arg in args:
            if _is_repo_path(arg) and not (root / arg).exists():
                found.append(f"README.md:{number}: no file {arg!r}: {line.strip()}")
    return found


def test_every_readme_command_names_an_existing_script_or_file() -> None:
    text = (ROOT / "README.md").read_text()
    assert len(code_lines(text)) >= 15
    assert problems(text) == []


def test_a_missing_script_or_file_is_named_with_its_line() -> None:
    text = "intro\n```bash\nmake run\n.venv/bin/ctramp-nonexistent --x 1\n" \
           ".venv/bin/python benchmarks/no_such_bench.py\nmake frobnicate\n```\n"
    found = problems(text)
    assert len(found) == 3, found
    assert found[0].startswith("README.md:4:") and "ctramp-nonexistent" in found[0]
    assert found[1].startswith("README.md:5:") and "benchmarks/no_such_bench.py" in found[1]
    assert found[2].startswith("README.md:6:") and "frobnicate" in found[2]


def test_readme_keeps_the_two_quick_start_commands_and_its_length() -> None:
    text = (ROOT / "README.md").read_text()
    block = text.split("## Quick start", 1)[1].split("```bash\n", 1)[1].split("```", 1)[0]
    assert [shlex.split(line, comments=True) for line in block.splitlines() if line.strip()] == \
        [["make", "run"], ["make", "test"]]
    assert len(text.splitlines()) <= 260
