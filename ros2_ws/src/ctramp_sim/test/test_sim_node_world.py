"""The sim node's world and sensor parameters at start-up: a bad terrain file or a value out of range
exits 2 naming the file or the parameter and its range; a randomised world and sensor start."""
import json
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

NODE = ["python", "-m", "ctramp_sim.sim_node", "--ros-args"]


def test_bad_world_and_sensor_exit_2_naming_what_is_wrong(spawn, tmp_path):
    cube = tmp_path / "cube.npy"
    np.save(cube, np.zeros((3, 64, 64), np.float32))
    (tmp_path / "cube.json").write_text(json.dumps({"resolution_m": 0.1}))
    for args, expected in (
            ([f"terrain_file:={cube}"], f"{cube}: wrong shape (3, 64, 64): need a 2-D height array"),
            (["lidar_channels:=200"], "parameter 'lidar_channels' must be in [1, 128], got 200"),
            (["lidar_mount_height_m:=3.0"], "parameter 'lidar_mount_height_m' must be in [0.25, 2], got 3.0"),
            (["terrain_family:=dem", f"dem_file:={tmp_path / 'absent.npy'}"], "absent.npy: no such file")):
        proc = spawn(NODE + [a for arg in args for a in ("-p", arg)], name=args[0].split(":=")[0])
        assert proc.wait(timeout=60) == 2
        assert expected in proc.log_path.read_text(), proc.log_path.read_text()[-1000:]


def test_a_randomised_world_and_sensor_start(spawn):
    proc = spawn(NODE + ["-p", "terrain_family:=terraces", "-p", "obstacle_kinds:=[walls, rocks]",
                         "-p", "obstacle_height_max_m:=1.4", "-p", "lidar_channels:=32",
                         "-p", "lidar_mount_height_m:=0.6", "-p", "lidar_mount_pitch_deg:=8.0",
                         "-p", "lidar_dropout_prob:=0.1", "-p", "real_time_factor:=0.0"], name="world")
    log = proc.log_path
    deadline = time.monotonic() + 60.0
    while "robot(s) on a" not in log.read_text() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert proc.poll() is None and "robot(s) on a" in log.read_text(), log.read_text()[-1000:]
