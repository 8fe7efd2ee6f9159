#!/usr/bin/env bash
# Build ros2_ws/src/ctramp_msgs from source into the virtual environment, which
# is the ROS prefix when ROS 2 Jazzy comes from PyPI wheels. Idempotent: skips
# the build when the installed package is newer than every source file.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="${VENV:-$root/.venv}"
src="$root/ros2_ws/src/ctramp_msgs"
build="$root/build/ctramp_msgs"
stamp="$venv/share/ctramp_msgs/.ctramp_build_stamp"

if [ -f "$stamp" ] && [ -z "$(find "$src" "$0" "$root/tools/cmake" -newer "$stamp" -type f | head -n 1)" ]; then
  echo "ctramp_msgs: up to date"
  exit 0
fi
py="$venv/bin/python"
site="$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
export CMAKE_PREFIX_PATH="$venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export PATH="$venv/bin:$PATH"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
start=$(date +%s)
mkdir -p "$build"
cmake -S "$src" -B "$build" -G "Unix Makefiles" \
  -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_INSTALL_PREFIX="$venv" \
  -DCMAKE_PROJECT_INCLUDE="$root/tools/cmake/fix_wheel_include_dirs.cmake" \
  -DPython3_EXECUTABLE="$py" \
  -DPYTHON_INSTALL_DIR="${site#$venv/}" \
  -DBUILD_TESTING=OFF > "$build.log" 2>&1 || { cat "$build.log"; exit 1; }
cmake --build "$build" -j"$(nproc)" >> "$build.log" 2>&1 || { tail -n 60 "$build.log"; exit 1; }
cmake --install "$build" >> "$build.log" 2>&1 || { tail -n 60 "$build.log"; exit 1; }
"$py" -c "from ctramp_msgs.msg import HeightMap, Trajectory, PeerTrajectoryUpdate" \
  || { echo "ctramp_msgs built but does not import"; exit 1; }
touch "$stamp"
echo "ctramp_msgs: built and installed into $venv in $(( $(date +%s) - start )) s"
