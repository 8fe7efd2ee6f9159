"""run_stack run directories: a fresh run per start, --resume reuses the last one's checkpoints."""
from __future__ import annotations

import argparse

import pytest

from ctramp_stack.runs import checkpoint_dir, last_run_dir, prepare_run_dir
from ctramp_stack.supervisor import build_specs


def test_fresh_runs_are_new_and_resume_returns_the_last(tmp_path, monkeypatch) -> None:
    with pytest.raises(FileNotFoundError, match="no previous run"):
        prepare_run_dir(tmp_path, resume=True)
    first = prepare_run_dir(tmp_path, resume=False)
    assert checkpoint_dir(first).is_dir() and last_run_dir(tmp_path) == first
    (checkpoint_dir(first) / "robot1.mapping.npz").write_bytes(b"x")
    monkeypatch.setattr("ctramp_stack.runs.os.getpid", lambda: 1)        # a second start, same second
    second = prepare_run_dir(tmp_path, resume=False)
    assert second != first and not any(checkpoint_dir(second).iterdir())
    assert prepare_run_dir(tmp_path, resume=True) == second == last_run_dir(tmp_path)


def test_mapping_nodes_get_the_run_checkpoint_dir_and_the_relay_restarts(tmp_path) -> None:
    args = argparse.Namespace(robots=2, params=None, no_sim=False, no_inference=True, seed=1, gui=False,
                              real_time=1.0, comm_range=10.0, record=None, run_dir=tmp_path / "run-x")
    specs = {s.name: s for s in build_specs(args)}
    want = f"checkpoint_dir:={tmp_path / 'run-x' / 'checkpoints'}"
    assert want in specs["mapping.robot1"].argv and want in specs["mapping.robot2"].argv
    assert specs["relay"].restartable and not specs["sim"].restartable
    del args.run_dir                                                        # no run directory: no checkpoints
    assert not any("checkpoint_dir" in a for a in build_specs(args)[1].argv)
