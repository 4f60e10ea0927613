<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>can_policy</name>
  <version>0.2.0</version>
  <description>CAN modules: the base and attribute modules (PyTorch, numpy inference),
    PPO with GAE and the curriculum, the trainer and evaluator, PPO from recorded bags, and
    attribute_node, which runs one module as a ROS 2 node.</description>
  <maintainer email="can-stack@example.org">CAN stack developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>can_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>can_sim</exec_depend>
  <exec_depend>can_ros</exec_depend>
  <exec_depend>can_bag</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
