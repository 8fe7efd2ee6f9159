"""benchmarks/live_ab.py: out-of-range options exit 2 naming them; the run watch ends a run at the
sim time asked for and turns a dead, silent or stalled stack into an error; and one short seed
pair end to end (two real stacks, coverage read at 15 s of sim time)."""
from __future__ import annotations

import functools
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@functools.cache
def _bench():
    spec = importlib.util.spec_from_file_location("live_ab_bench", ROOT / "benchmarks" / "live_ab.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module     # its dataclass looks its module up
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("argv, named", [
    (["--seeds", "0"], "--seeds must be 1..1000, got 0"),
    (["--first-seed", "999999"], "--first-seed must be >= 1000000"),
    (["--robots", "7"], "--robots must be 1..6, got 7"),
    (["--at-s", "-5"], "--at-s must be > 0 s, got -5"),
    (["--at-s", "nan"], "--at-s must be > 0 s, got nan"),
    (["--stall-s", "0"], "--stall-s must be > 0 s"),
    (["--startup-s", "inf"], "--startup-s must be > 0 s"),
    (["--domain-id", "300"], "--domain-id must be 0..101, got 300"),
    (["--expect-sign", "up"], "--expect-sign: invalid choice: 'up'"),
    (["--align", "wall"], "--align: invalid choice: 'wall'"),
    (["--stack-arg=--seed=3"], "--stack-arg --seed=3: this benchmark sets --seed itself"),
    (["--stack-arg=--no-inference"], "sets --no-inference itself"),
])
def test_out_of_range_options_exit_2_naming_them(argv, named, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        _bench().parse_args(argv)
    assert exc.value.code == 2
    assert named in capsys.readouterr().err


def test_the_script_exits_2_on_a_bad_option() -> None:
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "live_ab.py"), "--at-s", "0"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--at-s must be > 0 s, got 0" in proc.stderr, proc.stderr


def test_defaults_are_ten_unseen_seeds_two_robots_150_s_of_mapping_expecting_plus() -> None:
    args = _bench().parse_args([])
    assert (args.seeds, args.first_seed, args.robots, args.at_s, args.expect_sign) == (10, 1_000_000, 2, 150.0, "+")
    assert args.align == "mapping" and _bench().parse_args(["--align", "clock"]).align == "clock"
    assert 0 <= args.domain_id <= 101


def _watch(**kw):
    b = _bench()
    cfg = dict(robots=["robot1", "robot2"], at_s=20.0, stall_s=30.0, startup_s=60.0, align="clock") | kw
    return b.RunWatch(**cfg)


def test_watch_ends_once_every_robot_has_a_map_past_the_time() -> None:
    w = _watch()
    assert w.update(5.0, None, {}, None, []) == ""                          # starting up
    assert w.update(10.0, 1.0, {}, None, []) == ""
    assert w.update(25.0, 19.9, {"robot1": 19.5, "robot2": 19.5}, None, []) == ""
    assert w.update(26.0, 20.6, {"robot1": 20.5, "robot2": 19.5}, None, []) == ""   # robot2's map still older
    assert w.update(26.5, 21.0, {"robot1": 20.5, "robot2": 21.0}, None, []) == "done"
    assert w.detail == "" and w.rtf() == pytest.approx(20.0 / 16.5)


def test_watch_ends_after_the_grace_when_a_robot_map_no_longer_changes() -> None:
    w = _watch()
    w.update(1.0, 0.5, {}, None, [])
    assert w.update(30.0, 24.9, {"robot1": 24.5, "robot2": 3.0}, None, []) == ""
    assert w.update(31.0, 25.0, {"robot1": 24.5, "robot2": 3.0}, None, []) == "done"


def test_watch_errors_name_what_went_wrong() -> None:
    w = _watch()
    assert w.update(61.0, None, {}, None, []) == "error" and "no /clock within 60 s" in w.detail

    w = _watch()
    w.update(1.0, 12.0, {}, None, [])
    assert w.update(20.0, 12.0, {}, None, []) == ""
    assert w.update(31.5, 12.0, {}, None, []) == "error"
    assert w.detail == "sim time stalled at 12.0 s for 30 s of wall time"

    w = _watch()
    assert w.update(40.0, 26.0, {"robot1": 26.0}, None, []) == "error" and "no /robot2/map by sim 26.0 s" in w.detail

    w = _watch()
    assert w.update(3.0, None, {}, 2, ["[run_stack] error: model files missing in /x"]) == "error"
    assert w.detail == "run_stack exited with code 2 before the first /clock, before 20 s: " \
                       "[run_stack] error: model files missing in /x"

    w = _watch()
    w.update(1.0, 3.0, {}, None, [])
    out = ["[run_stack] sim exited with code 1", "[run_stack] error: sim exited with code 1"]
    assert w.update(2.0, 3.5, {}, 1, out) == "error"
    assert w.detail.startswith("run_stack exited with code 1 at sim 3.5 s, before 20 s") and "error: sim exited" in w.detail


def test_watch_aligned_on_mapping_reads_at_s_after_the_last_robot_started_mapping() -> None:
    w = _watch(align="mapping")
    assert w.read_at_s() is None
    assert w.update(1.0, 0.5, {}, None, []) == ""
    assert w.update(3.0, 2.0, {"robot1": 1.5}, None, []) == ""                  # robot2 still loading
    assert w.update(9.0, 7.2, {"robot1": 7.0, "robot2": 7.1}, None, [], 7.2) == ""
    assert w.read_at_s() == pytest.approx(27.2) and w.mapping_from_s == 7.2
    assert w.update(30.0, 26.0, {"robot1": 25.9, "robot2": 25.9}, None, [], 7.2) == ""   # the clock's 20 s are past
    assert w.update(31.0, 27.3, {"robot1": 27.3, "robot2": 27.2}, None, [], 7.2) == "done"
    w.update(32.0, 28.0, {"robot1": 28.0, "robot2": 28.0}, None, [], 9.9)
    assert w.read_at_s() == pytest.approx(27.2)     # the first time every robot was mapping holds


def test_watch_aligned_on_mapping_still_wants_every_robot_mapping_by_the_clock_deadline() -> None:
    w = _watch(align="mapping")
    w.update(1.0, 0.5, {}, None, [])
    assert w.update(20.0, 24.9, {"robot1": 24.5}, None, []) == ""
    assert w.update(21.0, 25.0, {"robot1": 24.9}, None, []) == "error"
    assert w.detail == "no /robot2/map by sim 25.0 s"

    w = _watch(align="mapping")
    assert w.update(3.0, 4.0, {}, 1, ["[run_stack] error: robot1 exited with code 1"]) == "error"
    assert w.detail.startswith("run_stack exited with code 1 at sim 4.0 s, before 20 s of mapping: ")


def test_watch_keeps_a_run_whose_robots_ran_out_of_frontiers() -> None:
    w = _watch()
    w.update(1.0, 3.0, {}, None, [])
    out = ["[run_stack] exploration ended: no reachable frontier left for any robot (team coverage 91.0%)"]
    assert w.update(9.0, 11.0, {"robot1": 10.5, "robot2": 10.5}, 0, out) == "ended"
    assert "no reachable frontier" in w.detail and "sim 11.0 s" in w.detail


@pytest.mark.ros
def test_a_configuration_error_stops_the_benchmark_with_exit_2(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "live_ab.py"), "--seeds", "3",
                           "--model-dir", str(tmp_path / "no_models"), "--out", str(tmp_path / "ab"),
                           "--domain-id", os.environ["ROS_DOMAIN_ID"]],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 2, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "seed 1000000 with prediction: ERROR run_stack exited with code 2" in proc.stdout
    assert "model files missing" in proc.stdout and "configuration error" in proc.stdout
    assert "seed 1000001" not in proc.stdout and "without prediction" not in proc.stdout


def _left_behind(marker: str) -> list[str]:
    found = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and int(d.name) != os.getpid():
            try:
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if marker in cmd:
                found.append(f"{d.name}: {cmd[:160]}")
    return found


@pytest.mark.ros
@pytest.mark.slow
def test_one_seed_pair_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "ab"
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "live_ab.py"), "--seeds", "1", "--at-s", "15",
                           "--out", str(out), "--domain-id", os.environ["ROS_DOMAIN_ID"]],
                          capture_output=True, text=True, timeout=480, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "CPU: " in proc.stdout.splitlines()[0]
    result = json.loads((out / "live_ab.json").read_text())
    assert result["seeds"] == [1_000_000] and len(result["rows"]) == 1 and result["align"] == "mapping"
    row = result["rows"][0]
    for key in ("with_prediction", "without_prediction"):
        run = row[key]
        assert run["error"] is None, run
        assert 0.0 < run["coverage"] <= 1.0 and run["rtf"] > 0.0 and run["wall_s"] > 0.0
        assert run["team_mapping_from_s"] is not None     # --align mapping: 15 s of driving for both
        assert run["read_at_s"] == pytest.approx(run["team_mapping_from_s"] + 15.0)
        assert run["sim_end_s"] >= run["read_at_s"]
        times = [t for t, _ in run["series"]]
        assert times == sorted(times) and times[-1] >= run["read_at_s"]
        assert (out / "logs" / Path(run["log"]).name).is_file()
    assert row["difference"] == pytest.approx(row["with_prediction"]["coverage"] - row["without_prediction"]["coverage"])
    text = (out / "live_ab.md").read_text()
    assert "| 1000000 |" in text
    assert "Verdict: team coverage 15 s after every robot was mapping is higher with the prediction on" in text
    assert "needed >= 1 of 1" in text
    assert not _left_behind(str(tmp_path)), "stack processes left running"
