#!/usr/bin/env bash
# The CAN stack's test command: the ament linters (flake8 with the ament configuration, pep257)
# and pytest over tests/ and the packages' test/ folders, all as pytest tests.
# Every process runs with DDS confined to loopback: inside a private network namespace with only
# `lo` where the kernel allows one (tools/ros-isolated), and with
# ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST always. Exits non-zero on any failure, and when no
# test ran (pytest's exit code 5). Extra arguments go to pytest (e.g. ./test.sh -k msgs).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
cd "$root"
# shellcheck source=/dev/null
source "$root/env.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
exec "$root/tools/ros-isolated" python -m pytest "$@"
