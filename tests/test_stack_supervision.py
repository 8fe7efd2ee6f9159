"""run_stack's supervisor with fake children (no ROS): restart policy, configuration errors,
stop order and escalation, a stop during a child's imports; --odom-noise, --no-sim --navigate
and per-method model files."""
import os
import signal
import sys
import time
from pathlib import Path

import pytest

import run_stack
from ctramp_stack import supervisor as sup_mod
from ctramp_stack.model_files import inference_methods
from ctramp_stack.supervisor import ChildSpec, Printer, Supervisor, build_specs

# A child that prints "ready", then exits on SIGINT with code 0 (or ignores SIGINT/SIGTERM).
OBEDIENT = ("import signal, sys, time\n"
            "signal.signal(signal.SIGINT, lambda *a: sys.exit(0))\n"
            "print('ready', flush=True)\n"
            "time.sleep(60)\n")
STUBBORN = ("import signal, time\n"
            "signal.signal(signal.SIGINT, signal.SIG_IGN); signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
            "print('ready', flush=True)\n"
            "time.sleep(60)\n")


class Lines(Printer):
    def __init__(self) -> None:
        super().__init__()
        self.tty = False
        self.lines: list[str] = []

    def line(self, text: str) -> None:
        self.lines.append(text)

    def wait_for(self, text: str, count: int = 1, timeout_s: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if sum(text in line for line in list(self.lines)) >= count:
                return True
            time.sleep(0.02)
        return False


def _spec(name: str, code: str, restartable: bool = True, order: int = 0) -> ChildSpec:
    return ChildSpec(name, [sys.executable, "-c", code], restartable=restartable, order=order)


def _poll_until(sup: Supervisor, done, timeout_s: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        sup.poll()
        if done():
            return True
        time.sleep(0.02)
    return False


def test_restarts_up_to_the_limit_then_stops_the_stack(tmp_path):
    printer = Lines()
    sup = Supervisor([_spec("mapping.robot1", "import sys; sys.exit(3)")], printer, tmp_path / "logs", 2)
    sup.start_all()
    assert _poll_until(sup, lambda: sup.failure is not None)
    child = sup.children[0]
    assert child.exit_codes == [3, 3, 3] and child.restarts == 2
    assert "mapping.robot1 exited 3 times (last code 3)" in sup.failure
    assert sum("restarting mapping.robot1" in line for line in printer.lines) == 2
    assert sup.stop_requested.is_set()
    sup.stop_all()
    assert (tmp_path / "logs" / "mapping.robot1.log").is_file()   # --log-dir: one log per child


def test_configuration_error_is_never_retried():
    sup = Supervisor([_spec("inference.robot1", "import sys; sys.exit(2)")], Lines(), None, 5)
    sup.start_all()
    assert _poll_until(sup, lambda: sup.failure is not None)
    assert sup.children[0].exit_codes == [2] and "configuration error" in sup.failure


def test_global_node_death_stops_the_stack():
    sup = Supervisor([_spec("sim", "import sys; sys.exit(1)", restartable=False),
                      _spec("mapping.robot1", OBEDIENT)], Lines(), None, 2)
    sup.start_all()
    # its SIGINT handler must be in place before the stop, or it exits 1 (a race on a loaded machine)
    assert sup.printer.wait_for("[mapping.robot1] ready")
    assert _poll_until(sup, lambda: sup.failure is not None)
    assert sup.failure == "sim exited with code 1"
    sup.stop_all()
    assert sup.children[1].proc.returncode == 0


def test_stop_order_reverse_start_recorder_last_and_escalation(monkeypatch):
    printer = Lines()
    specs = [_spec("sim", OBEDIENT, restartable=False), _spec("recorder", OBEDIENT, restartable=False, order=1),
             _spec("mapping.robot1", OBEDIENT), _spec("stubborn", STUBBORN)]
    sup = Supervisor(specs, printer, None, 2)
    sent: list[tuple[str, int, bool]] = []   # (child, signal, were the order-0 children all gone)
    real_signal = sup_mod._signal

    def spy(child, sig):
        first_done = all(c.proc.poll() is not None for c in sup.children if c.spec.order == 0)
        sent.append((child.spec.name, sig, first_done))
        real_signal(child, sig)

    monkeypatch.setattr(sup_mod, "_signal", spy)
    sup.start_all()
    assert printer.wait_for("] ready", count=4), printer.lines
    t0 = time.monotonic()
    sup.stop_all(grace_s=2.0)
    assert time.monotonic() - t0 < 3.0
    sigints = [name for name, sig, _ in sent if sig == signal.SIGINT]
    assert sigints == ["stubborn", "mapping.robot1", "sim", "recorder"]   # reverse start, recorder last
    assert [(n, s) for n, s, _ in sent if n == "stubborn"] == [
        ("stubborn", signal.SIGINT), ("stubborn", signal.SIGTERM), ("stubborn", signal.SIGKILL)]
    assert [done for n, s, done in sent if n == "recorder"] == [True]   # after everything else stopped
    assert any("stubborn did not stop, killing it" in line for line in printer.lines)
    codes = {c.spec.name: c.proc.returncode for c in sup.children}
    assert codes["sim"] == codes["recorder"] == codes["mapping.robot1"] == 0
    assert codes["stubborn"] == -signal.SIGKILL


def test_unknown_odom_noise_preset_exits_2_naming_the_choices(capsys):
    with pytest.raises(SystemExit) as exc:
        run_stack.parse_args(["--odom-noise", "wobbly"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "wobbly" in err and "none, jackal-wheel, bad" in err


def test_odom_noise_reaches_the_sim_parameters():
    from ctramp_sim.odom_noise_presets import ODOM_NOISE_PRESETS
    from ctramp_sim.sim_config import PARAMETERS

    for preset in ODOM_NOISE_PRESETS.values():
        assert set(preset) <= set(PARAMETERS)          # every preset key is a real sim parameter
    sim = next(s for s in build_specs(run_stack.parse_args(["--odom-noise", "jackal-wheel"])) if s.name == "sim")
    assert "odom_drift_m_per_sqrt_m:=0.02" in sim.argv and "odom_yaw_sigma_rad:=0.005" in sim.argv
    sim = next(s for s in build_specs(run_stack.parse_args([])) if s.name == "sim")
    assert not any(a.startswith("odom_") for a in sim.argv)


def test_no_sim_runs_navigators_only_with_navigate():
    names = [s.name for s in build_specs(run_stack.parse_args(["--no-sim"]))]
    assert "sim" not in names and not any(n.startswith("navigator") for n in names)
    names = [s.name for s in build_specs(run_stack.parse_args(["--no-sim", "--navigate"]))]
    assert "navigator.robot1" in names and "navigator.robot2" in names and "sim" not in names


def test_one_robot_runs_without_relay():
    names = [s.name for s in build_specs(run_stack.parse_args(["--robots", "1", "--no-inference"]))]
    assert names == ["sim", "mapping.robot1", "navigator.robot1"]
    assert "relay" in [s.name for s in build_specs(run_stack.parse_args(["--robots", "2"]))]


def test_selected_method_needs_only_its_files(tmp_path):
    robots = ["robot1", "robot2"]
    assert inference_methods(None, robots) == ["fill_residual"]   # ctramp_common.constants.DEFAULT_PREDICTION_METHOD
    p = tmp_path / "p.yaml"
    p.write_text("/**/inference:\n  ros__parameters:\n    method: vae\n")
    assert inference_methods(p, robots) == ["vae"]
    p.write_text("/**/inference:\n  ros__parameters:\n    method: vae\n"
                 "/robot2/inference:\n  ros__parameters:\n    method: vae_traj_raster\n")
    assert inference_methods(p, robots) == ["vae", "vae_traj_raster"]
    p.write_text("/**/elevation_mapping:\n  ros__parameters:\n    method: nonsense\n")
    assert inference_methods(p, robots) == ["fill_residual"]

    models = tmp_path / "models"
    for f in ("vae/ensemble.json", "vae/obstacle.safetensors", "vae/terrain.safetensors"):
        (models / f).parent.mkdir(parents=True, exist_ok=True)
        (models / f).write_bytes(b"x")
    p.write_text("/**/inference:\n  ros__parameters:\n    method: vae\n")
    assert sup_mod.missing_models(models, p, 2) == []
    assert "fill_residual/network.safetensors" in sup_mod.missing_models(models, None, 2)


def test_every_process_but_the_sim_and_recorder_runs_at_the_nice_level(tmp_path):
    from ctramp_stack.compose import compose

    args = run_stack.parse_args(["--robots", "2", "--record", str(tmp_path / "bag")])
    nice = {s.name: s.nice for s in build_specs(args)}
    assert nice.pop("sim") == 0 and nice.pop("recorder") == 0
    assert set(nice.values()) == {5}, nice          # mapping, navigator, inference, relay
    assert {s.name: s.nice for s in compose(build_specs(args), "robot")} == {
        "sim": 0, "robot1": 5, "robot2": 5, "relay": 5, "recorder": 0}
    assert {s.name: s.nice for s in compose(build_specs(args), "all")} == {"stack": 0, "recorder": 0}
    off = run_stack.parse_args(["--nice", "0"])
    assert {s.nice for s in build_specs(off)} == {0}
    assert sup_mod.with_niceness(["python", "-m", "x"], 5) == ["nice", "-n", "5", "python", "-m", "x"]
    assert sup_mod.with_niceness(["python", "-m", "x"], 0) == ["python", "-m", "x"]


def test_sched_batch_runs_the_niced_processes_as_sched_batch(tmp_path):
    import os
    import subprocess
    from ctramp_stack.compose import compose

    args = run_stack.parse_args(["--robots", "2", "--record", str(tmp_path / "bag"), "--sched", "batch"])
    batch = {s.name: s.batch for s in compose(build_specs(args), "robot")}
    assert batch == {"sim": False, "robot1": True, "robot2": True, "relay": True, "recorder": False}
    assert {s.name: s.batch for s in compose(build_specs(args), "all")} == {"stack": False, "recorder": False}
    assert not any(s.batch for s in build_specs(run_stack.parse_args([])))            # the default: normal
    argv = sup_mod.with_niceness([sys.executable, "-c", "import os; print(os.sched_getscheduler(0), os.nice(0))"],
                                 5, batch=True)
    assert argv[:3] == ["chrt", "--batch", "0"]
    policy, nice = subprocess.run(argv, capture_output=True, text=True, check=True).stdout.split()
    assert (int(policy), int(nice)) == (os.SCHED_BATCH, min(19, os.nice(0) + 5))   # nice adds to ours


@pytest.mark.parametrize("argv, needle", [(["--nice", "20"], "--nice must be 0..19, got 20"),
                                          (["--nice", "-1"], "--nice must be 0..19, got -1"),
                                          (["--executor", "multi"], "invalid choice: 'multi'"),
                                          (["--sched", "fifo"], "invalid choice: 'fifo'")])
def test_bad_nice_or_executor_exits_2(argv, needle, capsys):
    with pytest.raises(SystemExit) as exc:
        run_stack.parse_args(argv)
    assert exc.value.code == 2
    assert needle in capsys.readouterr().err


def test_executor_choice_reaches_every_child(monkeypatch):
    seen = {}
    monkeypatch.setattr(sup_mod, "run", lambda args: seen.setdefault("env", os.environ.get("CTRAMP_EXECUTOR")) and 0)
    monkeypatch.setenv("CTRAMP_EXECUTOR", "events")   # restored after the test: main() sets it
    run_stack.main(["--executor", "single"])
    assert seen["env"] == "single"          # the supervisor hands os.environ to every child
    assert run_stack.parse_args([]).executor == "events"


def test_a_child_stopped_while_it_imports_stops_quietly(tmp_path, monkeypatch):
    """run_stack stopped (Ctrl-C) a moment after its start: a child still importing exits 0 with
    no KeyboardInterrupt traceback (ctramp_common.child_entry)."""
    (tmp_path / "slow_to_import.py").write_text("import time\nprint('importing', flush=True)\ntime.sleep(30)\n")
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    printer = Lines()
    sup = Supervisor([ChildSpec("slow", [sys.executable, "-m", "slow_to_import"], restartable=True)], printer,
                     None, max_restarts=0)
    sup.start_all()
    assert printer.wait_for("[slow] importing")
    sup.stop_all()
    assert sup.children[0].proc.returncode == 0
    assert not any("Traceback" in line or "KeyboardInterrupt" in line for line in printer.lines), printer.lines


def test_dds_segments_are_cleaned_only_after_a_child_died_by_a_signal(monkeypatch):
    """A child killed by a signal leaves its Fast DDS segment in /dev/shm: after such a stop the
    supervisor removes the dead participants' segments (ctramp_common.dds_shm), else it does not look."""
    import ctramp_common.dds_shm as dds_shm

    calls = []
    monkeypatch.setattr(dds_shm, "remove_zombie_segments", lambda: calls.append(1) or 3)
    for code, cleaned in ((OBEDIENT, False), (STUBBORN, True)):
        printer = Lines()
        sup = Supervisor([_spec("child", code)], printer, None, 0)
        sup.start_all()
        assert printer.wait_for("] ready"), printer.lines
        calls.clear()
        sup.stop_all(grace_s=1.0)
        assert bool(calls) == cleaned
        assert any("removed 3 shared-memory segment(s)" in line for line in printer.lines) == cleaned
