<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vm_description</name>
  <version>0.1.0</version>
  <description>What the controller and the FRI driver side both read: the robots' URDFs and models (Pinocchio) with their limits, the mobile base's circle, pose helpers.</description>
  <maintainer email="vm@example.org">vm developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
