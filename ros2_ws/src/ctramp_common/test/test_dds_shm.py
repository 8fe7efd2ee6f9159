"""Zombie Fast DDS segments: removed when their owner is dead and they are old enough; a live
participant's segment, a fresh one and the shared port files stay."""
import os
import signal
import subprocess
import sys
import time

import pytest

from ctramp_common.dds_shm import SHM_DIR, remove_zombie_segments, zombie_segments

OLD = time.time() - 3600


def _files(d, name, age=OLD):
    for path in (d / name, d / f"{name}_el"):
        path.write_bytes(b"\0" * 64)
        os.utime(path, (age, age))


def test_dead_owners_segments_go_live_fresh_and_port_files_stay(tmp_path):
    _files(tmp_path, "fastrtps_00000000000000aa")                      # owner dead, old: a zombie
    _files(tmp_path, "fastrtps_00000000000000bb")                      # owner alive (holds the lock)
    _files(tmp_path, "fastrtps_00000000000000cc", age=time.time())     # just created, not locked yet
    _files(tmp_path, "fastrtps_port7411")                              # shared by a domain: never
    (tmp_path / "sem.fastrtps_port7411_mutex").write_bytes(b"\0")
    holder = subprocess.Popen([sys.executable, "-c", (
        "import fcntl, os, sys, time\n"
        f"fd = os.open({str(tmp_path / 'fastrtps_00000000000000bb_el')!r}, os.O_RDONLY)\n"
        "fcntl.flock(fd, fcntl.LOCK_EX); print('locked', flush=True); time.sleep(60)\n")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert [p.name for p in zombie_segments(tmp_path)] == ["fastrtps_00000000000000aa_el"]
        assert remove_zombie_segments(tmp_path) == 1
    finally:
        holder.kill()
        holder.wait()
    left = sorted(p.name for p in tmp_path.iterdir())
    assert "fastrtps_00000000000000aa" not in left and "fastrtps_00000000000000aa_el" not in left
    assert {"fastrtps_00000000000000bb", "fastrtps_00000000000000cc", "fastrtps_port7411",
            "fastrtps_port7411_el", "sem.fastrtps_port7411_mutex"} <= set(left)
    assert remove_zombie_segments(tmp_path, min_age_s=0.0) == 2        # bb's owner is gone now, cc too


@pytest.mark.ros
def test_a_killed_participants_segment_is_found_and_removed():
    if not SHM_DIR.is_dir():
        pytest.skip("no /dev/shm")
    before = {p.name for p in SHM_DIR.glob("fastrtps_*")}
    proc = subprocess.Popen([sys.executable, "-c", (
        "import rclpy, time\nfrom std_msgs.msg import String\n"
        "rclpy.init(); node = rclpy.create_node('shm_probe'); node.create_publisher(String, 'shm_probe', 10)\n"
        "print('up', flush=True); time.sleep(60)\n")], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "up"
        mine = [SHM_DIR / n for n in {p.name for p in SHM_DIR.glob("fastrtps_*")} - before
                if n.endswith("_el") and not n.startswith("fastrtps_port")]
        assert mine, "the participant made no shared-memory segment"
        assert not any(lock in zombie_segments(min_age_s=0.0) for lock in mine)   # alive: kept
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert all(lock in zombie_segments(min_age_s=0.0) for lock in mine)
    for lock in mine:   # age them past min_age_s, so that only what is already garbage goes
        os.utime(lock, (OLD, OLD))
    remove_zombie_segments()
    assert not any(lock.exists() or lock.with_name(lock.name[:-3]).exists() for lock in mine)
