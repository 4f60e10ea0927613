# The attribute_node of each stage of the compose graph (compose.yaml), keyed by node name.
# `module` comes from the command line (CAN_*_MODULE in compose.yaml); every parameter is
# documented in can_policy/config/attribute_node.yaml and AttributeNodeConfig.
/can/base:
  ros__parameters:
    use_sim_time: true
    instance: reach
/can/obstacle_0:
  ros__parameters:
    use_sim_time: true
    instance: obstacle_0
    explore: false
/can/door_0:
  ros__parameters:
    use_sim_time: true
    instance: door_0
    explore: false
/can/speed_limit_0:
  ros__parameters:
    use_sim_time: true
    instance: speed_limit_0
    explore: false
