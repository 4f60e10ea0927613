cmake_minimum_required(VERSION 3.8)
project(can_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

# Listed explicitly, as ros2/demos pendulum_msgs does: a new file must be added here.
set(msg_files
  "msg/RobotState.msg"
  "msg/ObstacleState.msg"
  "msg/DoorState.msg"
  "msg/SpeedLimitState.msg"
  "msg/ForceDisturbanceState.msg"
  "msg/Action.msg"
  "msg/StepReward.msg"
)
set(srv_files
  "srv/Reset.srv"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  ${srv_files}
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime std_msgs)
ament_package()
