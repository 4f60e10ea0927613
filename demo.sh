#!/usr/bin/env bash
# The main job: the point-mass cascade (base + obstacle module, then the zero-shot two-obstacle
# cascade) through ROS topics, recorded to bags/demo/, rendered, and reported. After ./setup.sh.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
# Its own graph, alone in a private network namespace: nodes of another user or terminal on this
# machine cannot join it (they would share /can/action). Watch it live with ./can-env instead:
# ./can-env ros2 run can_bringup demo
exec "$root/can-env" --isolated ros2 run can_bringup demo "$@"
