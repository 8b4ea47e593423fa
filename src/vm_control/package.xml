<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vm_control</name>
  <version>0.1.0</version>
  <description>Virtual-mechanism dual-arm control: robot models, virtual robot, extended-Jacobian IK, controller, simulation, launcher, recorder, player, plots.</description>
  <maintainer email="vm@example.org">vm developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>vm_description</exec_depend>
  <exec_depend>vm_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
