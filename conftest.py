"""Shared pytest set-up for the whole repository.

DDS hygiene: every test process keeps Fast DDS on this host
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) and uses a ROS_DOMAIN_ID of its own,
picked from the pid so parallel or back-to-back runs do not hear each other.
This runs at import time, before any test imports rclpy.

Fixtures:
- ``ros_node``: an rclpy context + node + executor in the test process, with
  ``spin_until(pred, timeout_s)`` that spins until pred() is true (never a fixed sleep).
- ``spawn``: starts a child process (a node under test) in the test's DDS domain;
  teardown sends SIGINT, then SIGTERM, then SIGKILL, so nothing is left behind.

At the end of a session, the Fast DDS shared-memory segments of participants killed by a signal
are removed from /dev/shm (ctramp_common.dds_shm).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Iterator

import pytest

REPO_ROOT = Path(__file__).resolve().parent
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
if "CTRAMP_TEST_DOMAIN_ID" in os.environ:
    os.environ["ROS_DOMAIN_ID"] = os.environ["CTRAMP_TEST_DOMAIN_ID"]
else:
    # 1..100 are valid on Linux for every participant count we use.
    os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)
    os.environ["CTRAMP_TEST_DOMAIN_ID"] = os.environ["ROS_DOMAIN_ID"]
os.environ.setdefault("PYTHONUNBUFFERED", "1")
os.environ.setdefault("MPLBACKEND", "Agg")


class RosTestNode:
    """A node in the test process plus helpers to wait on DDS without sleeps."""

    def __init__(self, name: str = "pytest_probe") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate: Callable[[], bool], timeout_s: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def wait_for_publisher(self, topic: str, timeout_s: float = 15.0) -> bool:
        return self.spin_until(lambda: self.node.count_publishers(topic) > 0, timeout_s)

    def wait_for_subscriber(self, topic: str, timeout_s: float = 15.0) -> bool:
        return self.spin_until(lambda: self.node.count_subscribers(topic) > 0, timeout_s)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        if self.context.ok():
            self.context.shutdown()


@pytest.fixture
def ros_node() -> Iterator[RosTestNode]:
    probe = RosTestNode()
    try:
        yield probe
    finally:
        probe.close()


def stop_process(proc: subprocess.Popen, grace_s: float = 5.0) -> int:
    """SIGINT, then SIGTERM, then SIGKILL the process group; returns the exit code."""
    for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            continue
    return proc.wait()


@pytest.fixture
def spawn(tmp_path: Path) -> Iterator[Callable[..., subprocess.Popen]]:
    """spawn(args, name=...) -> Popen; output goes to tmp_path/<name>.log."""
    procs: list[subprocess.Popen] = []

    def _spawn(args: list[str], name: str = "proc", env: dict | None = None) -> subprocess.Popen:
        full_env = dict(os.environ)
        full_env.update(env or {})
        log = open(tmp_path / f"{name}.log", "wb")
        proc = subprocess.Popen(
            args if args[0] != "python" else [sys.executable, *args[1:]],
            stdout=log, stderr=subprocess.STDOUT, env=full_env, cwd=REPO_ROOT,
            start_new_session=True,
        )
        proc.log_path = tmp_path / f"{name}.log"  # type: ignore[attr-defined]
        procs.append(proc)
        return proc

    yield _spawn
    for proc in procs:
        stop_process(proc)


TINY_MODEL_CELLS = 64


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory) -> Path:
    """A model directory with all three methods trained for one epoch on synthetic data
    (64 x 64 maps; seconds on the CPU). For tests of the nodes and the stack, not for accuracy."""
    import torch
    import yaml

    from ctramp_inference.training.configs import tiny_preset
    from ctramp_inference.training.datasets import write_synthetic_dataset
    from ctramp_inference.training.train import main as train_main

    torch.set_num_threads(2)
    root = tmp_path_factory.mktemp("tiny_models")
    write_synthetic_dataset(root / "data", n=8, cells=TINY_MODEL_CELLS, seed=3, max_steps=100)
    cfg = root / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(tiny_preset(32).to_dict()))
    train_main(["--config", str(cfg), "--data", str(root / "data"), "--out", str(root / "run"),
                "--epochs", "1"])
    return root / "run" / "models"


def pytest_sessionfinish(session, exitstatus) -> None:
    """Tests kill nodes on purpose (crash recovery, SIGKILL as a teardown's last resort): remove the
    Fast DDS shared-memory segments their dead participants left in /dev/shm."""
    from ctramp_common.dds_shm import remove_zombie_segments
    remove_zombie_segments()
