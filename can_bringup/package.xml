<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>can_bringup</name>
  <version>0.2.0</version>
  <description>Wires the CAN graph: one description of the nodes, executables, parameters and remaps, the
    compose launcher, the demo, the PPO loop on live nodes, and a one-process runner.</description>
  <maintainer email="can-stack@example.org">CAN stack developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>can_msgs</exec_depend>
  <exec_depend>can_ros</exec_depend>
  <exec_depend>can_sim</exec_depend>
  <exec_depend>can_bag</exec_depend>
  <exec_depend>can_policy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
