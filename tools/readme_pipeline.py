"""The README's "Your first dataset and model in 10 minutes" commands: parse, scale down, run, time.

    .venv/bin/python tools/readme_pipeline.py             # run the block as written, print wall times
    .venv/bin/python tools/readme_pipeline.py --list      # just print the parsed commands

The README is the single source: tests/test_readme_pipeline.py runs the same parsed commands
(with scaled-down flag values), so the README and the test cannot drift apart.
"""
from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIRST_RUN_HEADING = "### Your first dataset and model in 10 minutes"


def code_block_after(readme: str, heading: str) -> list[str]:
    """Lines of the first fenced code block after ``heading`` (ValueError when there is none)."""
    lines = readme.splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.strip() == heading)
    except StopIteration:
        raise ValueError(f"README has no heading {heading!r}") from None
    fence = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("```")), None)
    if fence is None:
        raise ValueError(f"no code block after {heading!r}")
    end = next(i for i in range(fence + 1, len(lines)) if lines[i].startswith("```"))
    return lines[fence + 1:end]


def commands(readme_path: Path = ROOT / "README.md", heading: str = FIRST_RUN_HEADING) -> list[list[str]]:
    """Each non-empty line of the block as argv (trailing '# ...' comments dropped)."""
    block = code_block_after(readme_path.read_text(), heading)
    return [argv for argv in (shlex.split(line, comments=True) for line in block) if argv]


def scale_down(argv: list[str], overrides: dict[str, str]) -> list[str]:
    """Replace the value of each ``--flag`` in ``overrides`` (appending flags the command lacks);
    the program and every other argument stay as written."""
    out = list(argv)
    for flag, value in overrides.items():
        if flag in out:
            out[out.index(flag) + 1] = value
        else:
            out += [flag, value]
    return out


def run_timed(argvs: list[list[str]], cwd: Path, env: dict | None = None) -> list[tuple[str, float, int]]:
    """Run in order, stop at the first failure; (command, wall s, exit code) per command run."""
    results = []
    for argv in argvs:
        t0 = time.perf_counter()
        code = subprocess.call(argv, cwd=cwd, env=env)
        results.append((shlex.join(argv), time.perf_counter() - t0, code))
        if code != 0:
            break
    return results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--list", action="store_true", help="print the commands, run nothing")
    args = ap.parse_args(argv)
    cmds = commands()
    if args.list:
        print("\n".join(shlex.join(c) for c in cmds))
        return 0
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    results = run_timed(cmds, ROOT, env)
    with open("/proc/cpuinfo") as f:
        cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), "?")
    print(f"\nCPU: {cpu}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    for cmd, wall, code in results:
        print(f"{wall:8.1f} s  exit {code}  {cmd}")
    print(f"{sum(w for _, w, _ in results):8.1f} s  total")
    return 0 if all(code == 0 for *_, code in results) and len(results) == len(cmds) else 1


if __name__ == "__main__":
    sys.exit(main())
