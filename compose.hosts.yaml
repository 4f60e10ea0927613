# The graph of compose.yaml split across hosts (README, "More than one machine"): on each host,
# with that host's env file (deploy/hosts/), start its share:
#   docker compose -f compose.yaml -f compose.hosts.yaml --env-file deploy/hosts/robot.env up
#   docker compose -f compose.yaml -f compose.hosts.yaml --env-file deploy/hosts/modules.env up
# (without containers: ./can-env ros2 run can_bringup compose_up -f compose.yaml
#  -f compose.hosts.yaml --env-file deploy/hosts/HOST.env --allow-network-discovery)
# Each service belongs to one host's profile: robot_host (sim, recorder; the discovery server
# is profile `discovery`), modules_host (base, obstacle_0; door_0 and speed_limit_0 keep their
# profiles). Discovery does not need multicast between the hosts: every node is a client of
# the Fast DDS discovery server (CAN_DISCOVERY_SERVER, ADDRESS:11811 of the robot host) or lists
# the other hosts as static peers (CAN_STATIC_PEERS). The addresses are the hosts' own: set
# them in the shell or the env files. Data goes over UDPv4 (FASTDDS_BUILTIN_TRANSPORTS).

x-hosts-env: &hosts-env
  ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
  # No default address: unset, compose stops and says so (empty: no discovery server).
  ROS_DISCOVERY_SERVER: ${CAN_DISCOVERY_SERVER?set CAN_DISCOVERY_SERVER=ROBOT_ADDRESS:11811 (or empty, with CAN_STATIC_PEERS)}
  ROS_STATIC_PEERS: ${CAN_STATIC_PEERS:-}

services:
  discovery:
    environment: *hosts-env
  sim:
    profiles: [robot_host]
    environment: *hosts-env
    # The modules start on another host: sim waits for them anyway (CAN_MIN_SUBSCRIBERS).
    depends_on: !override
      recorder:
        condition: service_started
  recorder:
    profiles: [robot_host]
    environment:
      <<: *hosts-env
      # It lists the graph to find the topics: a discovery server tells a plain client only of
      # the endpoints that match its own.
      ROS_SUPER_CLIENT: 'TRUE'
  base:
    profiles: [modules_host]
    environment: *hosts-env
  obstacle_0:
    profiles: [modules_host]
    environment: *hosts-env
  door_0:
    environment: *hosts-env
  speed_limit_0:
    environment: *hosts-env
