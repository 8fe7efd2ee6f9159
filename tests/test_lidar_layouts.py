"""Real LiDAR drivers' field layouts (tests/lidar_layouts.py: velodyne XYZIRT organized with NaN,
ouster-ros organized with zeros, an unorganized cloud with padding) through the PointCloud2
reader, and through ``run_stack.py --no-sim``: flat ground maps flat, the box is found, no
warning is logged, and what the sensors always do is counted on /diagnostics."""
from __future__ import annotations

import importlib.util
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
_spec = importlib.util.spec_from_file_location("lidar_layouts", HERE / "lidar_layouts.py")
layouts = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(layouts)
ROBOTS = {"robot1": "velodyne", "robot2": "ouster", "robot3": "padded"}
LOG_PROBLEM = re.compile(r"\[(WARN|ERROR|FATAL)\]|Traceback")


@pytest.mark.parametrize("layout", layouts.LAYOUTS)
def test_reader_takes_each_driver_layout(layout: str) -> None:
    from ctramp_common.conversions import pointcloud2_to_xyz

    msg = layouts.cloud(layout, frame_id="robot1/lidar")
    rings, cols, _, _, step = layouts.SPECS[layout]
    assert msg.point_step == step and len(msg.data) == msg.row_step * msg.height
    cast = layouts.cast(layout)[0].reshape(-1, 3)
    xyz = pointcloud2_to_xyz(msg)
    if layout == "velodyne":                     # organized, NaN where no return
        assert (msg.height, msg.width) == (rings, cols) and np.isnan(xyz).any()
        np.testing.assert_array_equal(xyz, cast)
    elif layout == "ouster":                     # organized, all-zero points where no return
        assert (msg.height, msg.width) == (rings, cols) and np.isfinite(xyz).all()
        np.testing.assert_array_equal(xyz, np.nan_to_num(cast, nan=0.0))
        assert np.count_nonzero(~xyz.any(axis=1)) == np.count_nonzero(np.isnan(cast[:, 0]))
    else:                                        # unorganized returns only, 16 padding bytes a point
        assert msg.height == 1 and msg.is_dense
        np.testing.assert_array_equal(xyz, cast[np.isfinite(cast).all(axis=1)])
    assert pointcloud2_to_xyz(layouts.cloud(layout, frame_id="f", empty=True)).shape[0] in (0, rings * cols)


def _health_figures(statuses: dict, robot: str) -> dict[str, str]:
    status = statuses.get(f"/{robot}/elevation_mapping: mapping")
    return {kv.key: kv.value for kv in status.values} if status is not None else {}


@pytest.mark.ros
def test_driver_layouts_map_right_through_run_stack_no_sim(ros_node, spawn, tmp_path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from ctramp_common.conversions import heightmap_from_msg, occupancy_grid_to_array
    from ctramp_common.qos import DIAGNOSTICS_QOS, MAP_QOS
    from ctramp_msgs.msg import HeightMap
    from nav_msgs.msg import OccupancyGrid

    log_path = tmp_path / "stack.log"
    log = open(log_path, "w+")
    stack = subprocess.Popen([sys.executable, str(ROOT / "run_stack.py"), "--no-sim", "--robots", "3", "--no-inference",
                              "--log-dir", str(tmp_path / "logs"), "--duration", "120"],
                             stdout=log, stderr=subprocess.STDOUT, cwd=ROOT, start_new_session=True,
                             env={**os.environ, "ROS_DOMAIN_ID": os.environ.get("ROS_DOMAIN_ID", "0")})
    node = ros_node.node
    maps: dict[str, HeightMap] = {}
    obstacles: dict[str, OccupancyGrid] = {}
    statuses: dict[str, object] = {}
    for rid in ROBOTS:
        node.create_subscription(HeightMap, f"/{rid}/elevation_map", lambda m, r=rid: maps.__setitem__(r, m), MAP_QOS)
        node.create_subscription(OccupancyGrid, f"/{rid}/obstacles", lambda m, r=rid: obstacles.__setitem__(r, m),
                                 MAP_QOS)
    node.create_subscription(DiagnosticArray, "/diagnostics",
                             lambda m: statuses.update({s.name: s for s in m.status}), DIAGNOSTICS_QOS)

    def fused(n: int) -> bool:
        return all(int(_health_figures(statuses, rid).get("map.scans_fused", 0)) >= n for rid in ROBOTS)

    try:
        drivers = spawn(["python", str(HERE / "lidar_layouts.py"), *(f"{r}:{l}" for r, l in ROBOTS.items()),
                         "--duration", "90"], name="drivers")
        assert ros_node.spin_until(lambda: fused(40), 60.0), \
            (log_path.read_text()[-3000:], drivers.log_path.read_text())
        stamp = {rid: maps[rid].header.stamp for rid in ROBOTS}   # the newest map after 40 scans
        assert ros_node.spin_until(lambda: all(obstacles[r].header.stamp == stamp[r] for r in ROBOTS), 10.0)
        assert stack.poll() is None, log_path.read_text()[-3000:]
    finally:
        if stack.poll() is None:
            os.killpg(stack.pid, signal.SIGINT)
        code = stack.wait(timeout=30)
        log.close()
    text = log_path.read_text()
    assert code == 0, text[-3000:]
    assert not LOG_PROBLEM.findall(text), [line for line in text.splitlines() if LOG_PROBLEM.search(line)]

    (x0, y0, _), (x1, y1, _) = layouts.BOX
    for rid, layout in ROBOTS.items():
        hm = heightmap_from_msg(maps[rid])
        res = hm.resolution_m
        centres = (np.arange(hm.elevation.shape[1]) + 0.5) * res + hm.origin_xy_m[0], \
            (np.arange(hm.elevation.shape[0]) + 0.5) * res + hm.origin_xy_m[1]
        cx, cy = np.meshgrid(*centres)
        near_box = (cx > x0 - 2 * res) & (cx < x1 + 2 * res) & (cy > y0 - 2 * res) & (cy < y1 + 2 * res)
        known = np.isfinite(hm.elevation)
        ground = known & ~near_box
        assert np.count_nonzero(ground) > 1000, (layout, np.count_nonzero(ground))
        assert np.abs(hm.elevation[ground]).max() < 0.03, (layout, np.abs(hm.elevation[ground]).max())  # flat
        found = occupancy_grid_to_array(obstacles[rid]) == 100
        assert np.count_nonzero(found & near_box) >= 5, layout                        # the box is found
        assert not np.any(found & ~near_box), (layout, np.argwhere(found & ~near_box)[:5])   # and nothing else

        figures = _health_figures(statuses, rid)
        assert int(figures["points.outside_map"]) > 0, (layout, figures)            # the wall beyond the edge
        assert not [k for k in figures if k.startswith("dropped.")], (layout, figures)
        if layout == "padded":                                                     # returns only
            assert figures["points.no_return"] == "0" and int(figures["clouds.empty"]) > 0, figures
        else:                                                                      # NaN / zeros counted
            assert int(figures["points.no_return"]) > 1000, (layout, figures)
        assert statuses[f"/{rid}/elevation_mapping: mapping"].hardware_id == rid
