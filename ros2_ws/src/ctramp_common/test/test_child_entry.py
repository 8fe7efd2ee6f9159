"""run_stack's children start through ctramp_common.child_entry: a SIGINT while a child still
imports is a quiet exit 0, and otherwise the child runs as ``python -m MODULE`` would."""
import os
import signal
import subprocess
import sys
import textwrap

from ctramp_common.child_entry import guarded


def _start(tmp_path, argv):
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    return subprocess.Popen([sys.executable, *argv], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env, start_new_session=True)


def test_sigint_while_importing_is_a_clean_stop(tmp_path):
    (tmp_path / "slow_to_import.py").write_text("import time\nprint('importing', flush=True)\ntime.sleep(30)\n")
    for argv, clean in ((["-m", "slow_to_import"], False),
                        (["-m", "ctramp_common.child_entry", "slow_to_import"], True)):
        proc = _start(tmp_path, argv)
        assert proc.stdout.readline().strip() == "importing"
        os.killpg(proc.pid, signal.SIGINT)
        out = proc.communicate(timeout=20)[0]
        if clean:
            assert proc.returncode == 0 and "Traceback" not in out, out
        else:   # what the wrapper is for
            assert proc.returncode != 0 and "KeyboardInterrupt" in out


def test_arguments_exit_code_and_main_module_pass_through(tmp_path):
    (tmp_path / "echo_args.py").write_text(textwrap.dedent("""
        import sys
        if __name__ == "__main__":
            print(repr(sys.argv[1:]), sys.argv[0].endswith("echo_args.py"), __spec__.name, flush=True)
            sys.exit(3)
    """))
    proc = _start(tmp_path, ["-m", "ctramp_common.child_entry", "echo_args", "--ros-args", "-p", "a:=1"])
    out = proc.communicate(timeout=20)[0]
    assert proc.returncode == 3
    assert out.strip() == "['--ros-args', '-p', 'a:=1'] True echo_args"


def test_guarded_starts_with_sigint_ignored_and_the_wrapper_restores_it(tmp_path):
    """The interpreter's own start-up (site, .pth files) cannot catch anything: guarded() starts it
    with SIGINT ignored, in the same process (exec), and the wrapper hands SIGINT back to Python."""
    (tmp_path / "report.py").write_text(textwrap.dedent("""
        import os, signal
        if __name__ == "__main__":
            print(os.getpid(), signal.getsignal(signal.SIGINT) is signal.default_int_handler, flush=True)
    """))
    py = sys.executable
    argv = guarded([py, "-m", "report"])
    assert argv[-4:] == [py, "-m", "ctramp_common.child_entry", "report"] and argv[0].endswith("sh")
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, text=True, env=env)
    pid, restored = proc.communicate(timeout=20)[0].split()
    assert int(pid) == proc.pid and restored == "True"   # exec'd, not a child of sh
    code = "import signal; print(signal.getsignal(signal.SIGINT) == signal.SIG_IGN)"
    ignored = subprocess.run([*argv[:-4], py, "-c", code], capture_output=True, text=True, timeout=20).stdout.strip()
    assert ignored == "True"   # what the interpreter starts with, before the wrapper runs


def test_guarded_wraps_module_runs_only():
    py = sys.executable
    assert guarded([py, "-m", "ctramp_sim.sim_node", "--ros-args"])[-5:] == [
        py, "-m", "ctramp_common.child_entry", "ctramp_sim.sim_node", "--ros-args"]
    assert guarded(["nice", "-n", "5", py]) == ["nice", "-n", "5", py]
    assert guarded([py, "-m", "ctramp_common.child_entry", "x"]) == [py, "-m", "ctramp_common.child_entry", "x"]
    proc = subprocess.run([py, "-m", "ctramp_common.child_entry"], capture_output=True, text=True, timeout=20)
    assert proc.returncode == 2 and "usage" in proc.stderr
