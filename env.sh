# Source this file (bash) to use the CAN stack: `source env.sh`.
# It activates .venv (the ROS 2 prefix: the Jazzy wheels live there), sources the colcon
# workspace ros_ws/install, keeps DDS discovery on this host, and, where ros2cli is not
# installed, puts a small `ros2 run` stand-in (tools/bin/ros2) on PATH.
CAN_ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
export CAN_ROOT
if [[ ! -x $CAN_ROOT/.venv/bin/python ]]; then
  echo "env.sh: $CAN_ROOT/.venv is missing: run ./setup.sh first" >&2
  return 2 2>/dev/null || exit 2
fi
# shellcheck source=/dev/null
source "$CAN_ROOT/.venv/bin/activate"
case ":${AMENT_PREFIX_PATH:-}:" in *":$VIRTUAL_ENV:"*) ;; *)
  export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;; esac
case ":${CMAKE_PREFIX_PATH:-}:" in *":$VIRTUAL_ENV:"*) ;; *)
  export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}" ;; esac
if [[ -f $CAN_ROOT/ros_ws/install/local_setup.bash ]]; then
  # colcon's setup scripts read unset variables: relax `set -u` while sourcing them.
  case $- in *u*) _can_nounset=1; set +u ;; *) _can_nounset=0 ;; esac
  # shellcheck source=/dev/null
  source "$CAN_ROOT/ros_ws/install/local_setup.bash"
  [[ $_can_nounset == 1 ]] && set -u
  unset _can_nounset
fi
export RMW_IMPLEMENTATION=${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
# Fast DDS over UDP loopback only, not its shared-memory transport: after a module process was
# killed (SIGKILL), the graph stalled for a second or more in 2 of 3 runs with shared memory and
# in 1 of 4 over UDP (tests/swap_scenario.py); latency is the same on loopback. Set
# FASTDDS_BUILTIN_TRANSPORTS=DEFAULT to get shared memory back.
export FASTDDS_BUILTIN_TRANSPORTS=${FASTDDS_BUILTIN_TRANSPORTS:-UDPv4}
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
export MUJOCO_GL=${MUJOCO_GL:-egl}
export PYTHONUNBUFFERED=1
if ! command -v ros2 >/dev/null 2>&1 || [[ $(command -v ros2) == "$CAN_ROOT/tools/bin/ros2" ]]; then
  case ":$PATH:" in *":$CAN_ROOT/tools/bin:"*) ;; *) export PATH="$CAN_ROOT/tools/bin:$PATH" ;; esac
fi
