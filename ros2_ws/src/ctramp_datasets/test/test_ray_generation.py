"""ctramp-generate-dataset --ray: the same bags as the process pool, retries, bad addresses.

Ray is the optional extra requirements-ray.txt, which `make test` installs, so these tests run in
CI (an ImportError here is a broken set-up, not a reason to skip). One local Ray instance serves
the whole module: its start-up (~10 s here) is the slow part.
"""
from __future__ import annotations

import os
import socket
import sys
import time
from pathlib import Path

import pytest

from ctramp_datasets import ray_runner
from ctramp_datasets.cli import main

# The shortest run the generator allows that still writes every topic; seconds per environment.
TINY = ["--sim-seconds", "1", "--cells", "64", "--lidar-steps", "90", "--no-progress"]

pytestmark = pytest.mark.timeout(180)


def test_unreachable_address_fails_fast_with_a_message(tmp_path: Path, capsys) -> None:
    # first in the module: before local_ray starts, so connect() does not reuse it
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    assert main(["--out", str(tmp_path), "--seeds", "0", "--ray", f"127.0.0.1:{port}", *TINY]) == 2
    assert time.monotonic() - t0 < 30
    err = capsys.readouterr().err
    assert f"cannot reach a Ray cluster at 127.0.0.1:{port}" in err and not (tmp_path / "env_000000").exists()


@pytest.fixture(scope="module")
def local_ray():
    import ray
    from ray import cloudpickle
    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # Ray workers cannot import test modules
    assert ray_runner.connect("local", workers=2)
    yield
    ray_runner.shutdown()


@pytest.mark.slow  # ~20 s with the module's Ray start-up
def test_ray_bags_are_byte_identical_to_the_process_pool(tmp_path: Path, local_ray) -> None:
    pool_out, ray_out = tmp_path / "pool", tmp_path / "ray"
    assert main(["--out", str(pool_out), "--seeds", "0:2", "--workers", "2", *TINY]) == 0
    assert main(["--out", str(ray_out), "--seeds", "0:2", "--workers", "2", "--ray", "local", *TINY]) == 0
    for seed in (0, 1):
        name = f"env_{seed:06d}"
        assert (ray_out / name / "DONE").is_file()
        for f in (f"{name}.mcap", "metadata.yaml"):
            assert (ray_out / name / f).read_bytes() == (pool_out / name / f).read_bytes(), f
    # resume on Ray: a DONE environment is left alone, a partial one is regenerated identically
    mtime0 = (ray_out / "env_000000" / "DONE").stat().st_mtime_ns
    (ray_out / "env_000001" / "DONE").unlink()
    assert main(["--out", str(ray_out), "--seeds", "0:2", "--ray", "local", *TINY]) == 0
    assert (ray_out / "env_000000" / "DONE").stat().st_mtime_ns == mtime0
    assert (ray_out / "env_000001" / "env_000001.mcap").read_bytes() == \
        (pool_out / "env_000001" / "env_000001.mcap").read_bytes()


def _flaky(job: tuple) -> dict:
    """Seed 0: the worker dies on the first try (a lost task); seed 1: fails once; seed 2: always fails."""
    seed, marker_dir = job
    marker = Path(marker_dir) / f"tried_{seed}"
    first = not marker.exists()
    marker.touch()
    if seed == 0 and first:
        os._exit(1)
    if seed == 2 or first:
        return {"seed": seed, "ok": False, "enospc": False, "error": "boom"}
    return {"seed": seed, "ok": True}


def test_failed_and_lost_tasks_are_retried_then_reported(tmp_path: Path, local_ray) -> None:
    results = {r["seed"]: r for r in ray_runner.run_tasks(_flaky, [(s, str(tmp_path)) for s in range(3)],
                                                          retries=2)}
    assert results[0]["ok"] and results[0]["attempts"] == 2  # lost worker -> resubmitted
    assert results[1]["ok"] and results[1]["attempts"] == 2
    assert not results[2]["ok"] and results[2]["attempts"] == 3 and results[2]["error"] == "boom"
