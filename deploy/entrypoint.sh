#!/usr/bin/env bash
# Entrypoint of the CAN stack image (Dockerfile): source ROS 2 Jazzy and the workspace, then run
# the service's command (e.g. `ros2 run can_sim sim_node --ros-args ...`).
set -e
# The setup scripts read unset variables: no `set -u` here.
# shellcheck source=/dev/null
source /opt/ros/jazzy/setup.bash
# shellcheck source=/dev/null
source /ws/ros_ws/install/setup.bash
exec "$@"
