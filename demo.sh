#!/usr/bin/env bash
# The main job: the point-mass cascade (base + obstacle module, then the zero-shot two-obstacle
# cascade) through ROS topics, recorded to bags/demo/, rendered, and reported. After ./setup.sh.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
exec "$root/can-env" ros2 run can_bringup demo "$@"
