# The CAN stack's ROS 2 graph, one service per node: the simulator, the cascade's modules (one
# attribute_node each), the recorder, and the trainer. docs/compose.md tells how to run it, with
# `docker compose up` on a real machine or `./can-env compose_up` here (no container engine).
#
# Wiring (namespace /can): base -> obstacle_0 [-> door_0] [-> speed_limit_0] -> sim. Each module
# publishes /can/<instance>/action; sim takes the final action from ${CAN_ACTION}. The optional
# stages are profiles; deploy/*.env turn one on together with the matching task and wiring:
#   docker compose --env-file deploy/door.env up
# Parameters: deploy/params/*.yaml (the constant ones) and the CAN_* variables below (the ones a
# deployment changes), each with its default. DDS: host network, discovery on this host only.

x-compose-launcher:
  container_root: /ws        # the image's WORKDIR: compose_up maps it to the repository root

x-can-node: &can-node
  image: can-stack:jazzy
  build:
    context: .
    dockerfile: Dockerfile
  # Host networking: every node sees the others over the host's loopback, so discovery can
  # stay LOCALHOST; ipc: host lets Fast DDS use shared memory between the containers when
  # FASTDDS_BUILTIN_TRANSPORTS=DEFAULT is set (the default here is UDP loopback, see env.sh).
  network_mode: host
  ipc: host
  working_dir: /ws
  environment: &can-env
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
    ROS_AUTOMATIC_DISCOVERY_RANGE: ${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
    RMW_IMPLEMENTATION: ${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
    # UDP loopback, not shared memory: fewer stalls after a module is killed (see env.sh).
    FASTDDS_BUILTIN_TRANSPORTS: ${FASTDDS_BUILTIN_TRANSPORTS:-UDPv4}
    MUJOCO_GL: ${MUJOCO_GL:-egl}
    PYTHONUNBUFFERED: '1'
  volumes:
    - ${CAN_BAGS:-./bags}:/ws/bags
  # rclpy shuts a node down cleanly on SIGINT (the recorder then closes its bag).
  stop_signal: SIGINT
  stop_grace_period: 10s

services:
  sim:
    <<: *can-node
    # Lockstep: sim waits until CAN_MIN_SUBSCRIBERS nodes (modules + recorder) subscribe to
    # state/robot and the final stage publishes, so the modules may start in any order.
    command: >-
      ros2 run can_sim sim_node --ros-args --params-file deploy/params/sim.yaml
      -r __ns:=/can -r action:=${CAN_ACTION:-/can/obstacle_0/action}
      -p task:=${CAN_TASK:-point_mass:reach+obstacle}
      -p min_subscribers:=${CAN_MIN_SUBSCRIBERS:-3}
      -p max_episodes:=${CAN_MAX_EPISODES:-0}
      -p seed:=${CAN_SEED:-0}
      -p episode_steps:=${CAN_EPISODE_STEPS:-0}
    depends_on:
      base:
        condition: service_started
      obstacle_0:
        condition: service_started
      recorder:
        condition: service_started

  base:
    <<: *can-node
    command: >-
      ros2 run can_policy attribute_node --ros-args --params-file deploy/params/modules.yaml
      -r __ns:=/can -r __node:=base -p module:=${CAN_BASE_MODULE:-point_mass_base}
      -r action_out:=/can/base/action

  obstacle_0:
    <<: *can-node
    command: >-
      ros2 run can_policy attribute_node --ros-args --params-file deploy/params/modules.yaml
      -r __ns:=/can -r __node:=obstacle_0 -p module:=${CAN_OBSTACLE_MODULE:-point_mass_obstacle}
      -r action_in:=/can/base/action -r action_out:=/can/obstacle_0/action

  door_0:
    <<: *can-node
    profiles: [door]
    command: >-
      ros2 run can_policy attribute_node --ros-args --params-file deploy/params/modules.yaml
      -r __ns:=/can -r __node:=door_0 -p module:=${CAN_DOOR_MODULE:-point_mass_door}
      -r action_in:=/can/obstacle_0/action -r action_out:=/can/door_0/action

  speed_limit_0:
    <<: *can-node
    profiles: [speed_limit]
    command: >-
      ros2 run can_policy attribute_node --ros-args --params-file deploy/params/modules.yaml
      -r __ns:=/can -r __node:=speed_limit_0
      -p module:=${CAN_SPEED_LIMIT_MODULE:-point_mass_speed_limit}
      -r action_in:=${CAN_SPEED_LIMIT_IN:-/can/door_0/action}
      -r action_out:=/can/speed_limit_0/action

  recorder:
    <<: *can-node
    # Records every can_msgs topic into bags/rosbag2_<date-time>/ (the bags volume).
    working_dir: /ws/bags
    command: >-
      ros2 run can_bag recorder --ros-args --params-file /ws/deploy/params/recorder.yaml
      -r __ns:=/can

  discovery:
    <<: *can-node
    profiles: [discovery]
    # The Fast DDS discovery server of a graph split across hosts (compose.hosts.yaml): every
    # node is its client through ROS_DISCOVERY_SERVER; it listens on UDP CAN_DISCOVERY_PORT.
    command: >-
      fastdds discovery --server-id 0 --udp-address ${CAN_DISCOVERY_ADDRESS:-0.0.0.0}
      --udp-port ${CAN_DISCOVERY_PORT:-11811}

  trainer:
    <<: *can-node
    profiles: [train]
    # Not a ROS node: the console trainer, writing runs/<run name>/ (the runs volume).
    command: >-
      ros2 run can_policy train --task ${CAN_TRAIN_TASK:-point_mass:reach}
      --out-dir runs --run-name ${CAN_TRAIN_RUN:-compose_base}
    volumes:
      - ${CAN_RUNS:-./runs}:/ws/runs
