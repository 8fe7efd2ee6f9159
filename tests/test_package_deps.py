"""Every ament_python package's package.xml lists what its modules import at run time: the
other workspace packages, ROS message/library packages and the rosdep keys of third-party
Python modules (found by parsing every import in the package's modules, tests excluded)."""
import ast
import re
import subprocess
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "ros2_ws" / "src"
ROSDEP_KEYS = {
    "numpy": "python3-numpy", "numba": "python3-numba-pip", "cv2": "python3-opencv", "yaml": "python3-yaml", "tqdm": "python3-tqdm",
    "matplotlib": "python3-matplotlib", "rosbags": "python3-rosbags-pip", "torch": "python3-torch-pip",
    "safetensors": "python3-safetensors-pip", "pybullet": "python3-pybullet-pip",
    "mcap": "python3-mcap-pip", "zstandard": "python3-zstandard",
}
ROS_PACKAGES = {"rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "std_srvs", "geometry_msgs",
                "nav_msgs", "sensor_msgs", "rosgraph_msgs", "diagnostic_msgs", "ctramp_msgs", "tf2_msgs"}
ALL_PACKAGES = sorted(p.parent.name for p in SRC.glob("ctramp_*/setup.py"))


def _committed(packages: list[str]) -> list[str]:
    """The packages git tracks (a package still being written, untracked, is its author's to finish)."""
    try:
        out = subprocess.run(["git", "ls-files", "*/setup.py"], cwd=SRC, capture_output=True, text=True,
                             timeout=30, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return packages
    tracked = {Path(line).parent.name for line in out.splitlines()}
    return [p for p in packages if p in tracked] or packages


PACKAGES = _committed(ALL_PACKAGES)


def imported_roots(pkg: str) -> set[str]:
    roots: set[str] = set()
    for path in (SRC / pkg / pkg).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                roots |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                roots.add(node.module.split(".")[0])
    return roots


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_lists_every_runtime_dependency(pkg):
    xml = (SRC / pkg / "package.xml").read_text()
    listed = set(re.findall(r"<(?:exec_depend|depend)>\s*([^<\s]+)\s*</", xml))
    roots = imported_roots(pkg)
    needed = {ROSDEP_KEYS[r] for r in roots if r in ROSDEP_KEYS}
    needed |= {r for r in roots if r in ROS_PACKAGES or (r.startswith("ctramp_") and r in ALL_PACKAGES)}
    needed.discard(pkg)
    assert not needed - listed, f"{pkg}/package.xml lacks {sorted(needed - listed)}"
