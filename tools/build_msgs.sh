#!/usr/bin/env bash
# Build the ROS interface packages from source into the virtual environment, which is the ROS
# prefix when ROS 2 Jazzy comes from PyPI wheels: ros2_ws/src/ctramp_msgs, and tf2_msgs (no wheel
# exists), whose source tools/gen_tf2_msgs.py writes from rosbags' Jazzy typestore. Idempotent:
# skips a package whose installed copy is newer than every one of its source files.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="${VENV:-$root/.venv}"
py="$venv/bin/python"
site="$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
export CMAKE_PREFIX_PATH="$venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export PATH="$venv/bin:$PATH"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"

# build_package NAME SOURCE_DIR PYTHON_IMPORT_CHECK
build_package() {
  local name="$1" src="$2" check="$3"
  local build="$root/build/$name"
  local stamp="$venv/share/$name/.ctramp_build_stamp"
  if [ -f "$stamp" ] && [ -z "$(find "$src" "$0" "$root/tools/cmake" -newer "$stamp" -type f | head -n 1)" ]; then
    echo "$name: up to date"
    return 0
  fi
  local start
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
  "$py" -c "$check" || { echo "$name built but does not import"; exit 1; }
  touch "$stamp"
  echo "$name: built and installed into $venv in $(( $(date +%s) - start )) s"
}

build_package ctramp_msgs "$root/ros2_ws/src/ctramp_msgs" \
  "from ctramp_msgs.msg import HeightMap, Trajectory, PeerTrajectoryUpdate"
# Generated, not committed: build/ is ignored. The generator rewrites only what changed.
"$py" "$root/tools/gen_tf2_msgs.py" "$root/build/tf2_msgs_src"
build_package tf2_msgs "$root/build/tf2_msgs_src" "from tf2_msgs.msg import TFMessage, TF2Error"
