# Parameters of attribute_node (can_policy/can_policy/ros/attribute_node.py, AttributeNodeConfig).
# One file can hold several nodes, keyed by node name (set with -r __node:=NAME); the
# /**/ prefix matches the node in any namespace.
/**/base:
  ros__parameters:
    module: point_mass_base
    instance: reach
/**/obstacle_0:
  ros__parameters:
    module: point_mass_obstacle
    instance: obstacle_0
    explore: false
/**/obstacle_1:
  ros__parameters:
    module: point_mass_obstacle
    instance: obstacle_1
