<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vm_control</name>
  <version>0.1.0</version>
  <description>Virtual-mechanism dual-arm control, in rooms: the method (ROS-free: virtual robot, extended-Jacobian IK, controller, command guard, scenarios), bags, run metrics, plots and 3D view, tools (launcher, offline simulation) and the nodes (controller, recorder, player, live view).</description>
  <maintainer email="vm@example.org">vm developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>vm_description</exec_depend>
  <exec_depend>vm_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-mcap-protobuf-support</exec_depend>
  <exec_depend>python3-foxglove-sdk</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>   <!-- launch/*.launch.py on a full ROS 2 install only -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
