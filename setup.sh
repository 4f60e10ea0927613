#!/usr/bin/env bash
# One-command setup of the CAN stack on a fresh machine (safe and quick to run again):
#   1. a virtual environment in .venv with every pinned dependency of requirements.txt,
#   2. the ROS 2 wheels' CMake exports pointed at that venv (tools/fix_ros_wheel_prefix.py),
#   3. the colcon workspace ros_ws/ built (can_msgs, can_ros, can_sim, can_bag, can_policy, can_bringup).
# The venv is the ROS prefix: env.sh sets AMENT_PREFIX_PATH and CMAKE_PREFIX_PATH to it.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
cd "$root"
python=${CAN_PYTHON:-python3.11}
command -v "$python" >/dev/null || python=python3
if ! "$python" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
  echo "setup.sh: the ROS 2 Jazzy wheels need CPython 3.11; $python is $("$python" -V)" >&2
  exit 1
fi
start=$(date +%s)

# MuJoCo's offscreen renderer needs EGL (or OSMesa); install the system libraries if missing.
if ! ldconfig -p | grep -q 'libEGL.so.1' || ! ldconfig -p | grep -q 'libOSMesa'; then
  if [[ $(id -u) == 0 ]] && command -v apt-get >/dev/null; then
    echo '== system libraries for offscreen rendering (apt)'
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
      libegl1 libgl1 libosmesa6 >/dev/null
  else
    echo 'setup.sh: warning: libEGL/libOSMesa missing; videos fall back to matplotlib frames' >&2
  fi
fi

if [[ ! -x .venv/bin/python ]]; then
  echo "== creating .venv with $("$python" -V)"
  "$python" -m venv .venv
fi
stamp=.venv/.requirements.sha256
want=$(cat requirements.txt setup.sh | sha256sum | cut -d' ' -f1)
if [[ ! -f $stamp || $(cat "$stamp") != "$want" ]]; then
  echo '== installing pinned dependencies (requirements.txt)'
  .venv/bin/python -m pip install -q --disable-pip-version-check 'pip==23.2.1' 'setuptools==79.0.1' 'wheel==0.45.1'
  .venv/bin/python -m pip install -q --disable-pip-version-check -r requirements.txt
  echo "$want" > "$stamp"
else
  echo '== dependencies already installed (requirements.txt unchanged)'
fi
.venv/bin/python tools/fix_ros_wheel_prefix.py

if command -v npm >/dev/null 2>&1; then
  # The MCAP and ROS 2 CDR libraries Foxglove Studio uses, pinned by package-lock.json: the
  # outside reader of tests/test_foreign_readers.py (skipped where npm or the registry is not).
  echo '== Foxglove reader libraries (tools/foxglove_reader)'
  timeout 300 npm ci --prefix tools/foxglove_reader --no-audit --no-fund --silent \
    || echo 'setup.sh: npm ci failed; the Foxglove reader test will be skipped' >&2
fi

echo '== building the colcon workspace ros_ws/'
# shellcheck source=/dev/null
source "$root/env.sh"
mkdir -p ros_ws
(cd ros_ws && colcon build --symlink-install --base-paths ../can_msgs ../can_ros ../can_sim ../can_bag \
  ../can_policy ../can_bringup \
  --event-handlers console_cohesion- summary+ >build.out 2>&1) || {
  cat ros_ws/build.out >&2; echo 'setup.sh: colcon build failed (ros_ws/log/latest_build)' >&2; exit 1; }
tail -n 3 ros_ws/build.out

cat <<TXT
== setup done in $(( $(date +%s) - start )) s
Use the environment:   source env.sh        (or prefix a command with ./can-env)
Run the tests:         ./test.sh
Look at the graph:     ./can-env ros2 topic list -t
TXT
