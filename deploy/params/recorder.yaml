# The recorder of the compose graph (compose.yaml, service recorder), node /can/recorder.
# No `output`: the bag goes to rosbag2_<date-time>/ in the working directory, the bags volume.
# Parameters: can_bag/can_bag/ros/recorder_node.py.
/can/recorder:
  ros__parameters:
    use_sim_time: true      # log times from /clock, as ros2 bag record --use-sim-time
    # the step messages, the scene (markers, joint states, poses), /clock and /diagnostics
    type_packages: [can_msgs, visualization_msgs, sensor_msgs, geometry_msgs, rosgraph_msgs,
                    diagnostic_msgs]
    discovery_interval: 0.2
    compression: zstd
    flush_interval: 0.5
