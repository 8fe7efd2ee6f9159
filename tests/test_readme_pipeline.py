"""The README's "Your first dataset and model in 10 minutes" block, end to end, in a temp directory.

The commands are parsed from README.md (tools/readme_pipeline.py), so the README and this test
cannot drift apart. They run in order and unchanged, except for a test-only scale-down of flag
values (scale_down(): 5 short environments including the README's test seeds, the `tiny`
preset instead of `cpu`, a few training steps per stage); every command, program and path is
the README's. The README's own wall times come from `tools/readme_pipeline.py`.
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("readme_pipeline", ROOT / "tools" / "readme_pipeline.py")
readme_pipeline = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(readme_pipeline)

PROGRAMS = ["ctramp-generate-dataset", "ctramp-build-dataset", "ctramp-train", "ctramp-predict", "ctramp-benchmark"]


def scale_down(tiny_config: Path) -> dict[str, dict[str, str]]:
    return {
        # 3 train/val environments + the README's test seeds, short coarse episodes
        "ctramp-generate-dataset": {"--seeds": "0:3,10:12", "--sim-seconds": "15", "--cells": "128",
                                    "--lidar-steps": "180", "--no-progress": None},
        "ctramp-build-dataset": {"--no-progress": None},
        "ctramp-train": {"--config": str(tiny_config), "--max-minutes": "0.02", "--epochs": "1", "--limit": "16"},
        "ctramp-predict": {},
        "ctramp-benchmark": {"--n-panels": "1"},
    }


def _apply(argv: list[str], overrides: dict[str, str | None]) -> list[str]:
    values = {k: v for k, v in overrides.items() if v is not None}
    switches = [k for k, v in overrides.items() if v is None and k not in argv]
    return readme_pipeline.scale_down(argv, values) + switches


def _flag(argv: list[str], name: str) -> str:
    return argv[argv.index(name) + 1]


def test_readme_block_is_the_documented_pipeline() -> None:
    cmds = readme_pipeline.commands()
    assert [Path(c[0]).name for c in cmds] == PROGRAMS
    assert all(c[0].startswith(".venv/bin/") for c in cmds)


class _Parsed(Exception):
    """Raised after a successful parse, so a tool's main() stops before doing anything."""


def _console_scripts() -> dict[str, str]:
    """ctramp-* script -> 'module:function' from the workspace's setup.py files (not the venv)."""
    pattern = re.compile(r'"(ctramp-[\w-]+) = ([\w.]+:\w+)"')
    return {name: target for setup in (ROOT / "ros2_ws" / "src").glob("*/setup.py")
            for name, target in pattern.findall(setup.read_text())}


def _readme_tool_lines() -> list[list[str]]:
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"^```bash\n(.*?)^```", text, flags=re.S | re.M)
    argvs = [shlex.split(line, comments=True) for block in blocks for line in block.splitlines()]
    return [a for a in argvs if a and Path(a[0]).name.startswith("ctramp-")]


def test_every_readme_tool_command_parses(monkeypatch) -> None:
    """Every `ctramp-*` line in the README's bash blocks is accepted by that tool's own parser."""
    real = argparse.ArgumentParser.parse_args

    def parse_then_stop(self, args=None, namespace=None):
        real(self, args, namespace)  # SystemExit(2) on an unknown flag or a bad value
        raise _Parsed

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_then_stop)
    scripts = _console_scripts()
    lines = _readme_tool_lines()
    assert len(lines) >= 10
    for argv in lines:
        module, func = scripts[Path(argv[0]).name].split(":")
        with pytest.raises(_Parsed):
            getattr(importlib.import_module(module), func)(argv[1:])


@pytest.mark.slow
def test_readme_first_run_end_to_end(tmp_path: Path) -> None:
    from ctramp_datasets.cli import parse_seeds
    from ctramp_inference.benchmark.cli import ALL_METHODS
    from ctramp_inference.models.bundle import load_ctramp
    from ctramp_inference.predictor import MapPredictor
    from ctramp_inference.training.configs import tiny_preset

    venv = ROOT / ".venv" if (ROOT / ".venv" / "bin").is_dir() else Path(sys.prefix)
    (tmp_path / ".venv").symlink_to(venv)  # the README's `.venv/bin/...` paths, run from tmp_path
    tiny = tmp_path / "tiny.yaml"
    tiny.write_text(yaml.safe_dump(tiny_preset(32).to_dict()))
    overrides = scale_down(tiny)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", OMP_NUM_THREADS="2")
    cmds = {Path(c[0]).name: _apply(c, overrides[Path(c[0]).name]) for c in readme_pipeline.commands()}

    def run(name: str) -> list[str]:
        argv = cmds[name]
        t0 = time.perf_counter()
        proc = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
        assert proc.returncode == 0, f"{shlex.join(argv)}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
        print(f"{time.perf_counter() - t0:6.1f} s  {shlex.join(argv)}")
        return argv

    gen = run("ctramp-generate-dataset")
    bags = sorted((tmp_path / _flag(gen, "--out")).glob("env_*"))
    assert [int(b.name[4:]) for b in bags] == parse_seeds(_flag(gen, "--seeds"))
    assert all((b / "DONE").is_file() and (b / "metadata.yaml").is_file() for b in bags)

    build = run("ctramp-build-dataset")
    data = tmp_path / _flag(build, "--out")
    manifest = json.loads((data / "manifest.json").read_text())
    t_lo, t_hi = (int(v) for v in _flag(build, "--test-seeds").split(":"))
    assert manifest["splits"]["test"]["seeds"] == list(range(t_lo, t_hi))
    assert manifest["splits"]["val"]["seeds"] and manifest["splits"]["train"]["seeds"]
    assert manifest["split_rule"]["test"] == f"seeds {t_lo}:{t_hi}"
    for split in ("train", "val", "test"):
        info = manifest["splits"][split]
        assert info["n_triplets"] > 0 and info["n_pairs"] > 0, split
        assert all((data / f).is_file() for f in info["triplet_shards"] + info["pair_shards"])

    train = run("ctramp-train")
    models = tmp_path / _flag(train, "--out") / "models"
    assert load_ctramp(models).cfg.map_cells == 32
    for method in ("vae", "vae_cl", "vae_traj_raster"):
        MapPredictor.load(models, method)

    pred = run("ctramp-predict")
    p = np.load(tmp_path / _flag(pred, "--out"))
    assert p.shape == (manifest["map_cells"],) * 2 and p.dtype == np.float32 and np.isfinite(p).any()
    assert (tmp_path / _flag(pred, "--png")).stat().st_size > 0

    bench = run("ctramp-benchmark")
    out = tmp_path / _flag(bench, "--out")
    result = json.loads((out / "metrics.json").read_text())
    assert {m: v["status"] for m, v in result["methods"].items()} == {m: "ok" for m in ALL_METHODS}
    md = (out / "benchmark.md").read_text()
    for method in ALL_METHODS:
        assert f"| {method} | ok |" in md, method

    # bad input, each one line naming the path, exit 2: a dataset of another map size for these models
    other = tmp_path / "other_dataset"
    other.mkdir()
    for f in manifest["splits"]["test"]["triplet_shards"]:
        (other / f).symlink_to(data / f)
    (other / "manifest.json").write_text(json.dumps(dict(manifest, size_m=2 * manifest["size_m"])))
    proc = subprocess.run(readme_pipeline.scale_down(bench, {"--data": str(other), "--out": str(tmp_path / "b2")}),
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1 and str(models.relative_to(tmp_path)) in err[0], proc.stderr
