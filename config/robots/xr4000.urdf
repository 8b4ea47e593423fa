<?xml version="1.0"?>
<!--
  Nomad XR4000 holonomic mobile base, as the planar base that carries the PA10-7C in the paper's
  simulation scenario. Kinematics and a visual that is a simple primitive (a cylinder) drawn at
  the assumed dimensions; no meshes, no inertials.

  ROBOTS.md: no public source gives the XR4000's diameter, deck height or speed limits, so every
  number below except the joint type is an ASSUMPTION:
  * world -> base_link: planar joint (x, y, theta), pinocchio nq 4 (x, y, cos theta, sin theta),
    nv 3. base_link is on the floor (z = 0) under the base centre.
  * Planar limits: x and y within +-10 m (a lab floor), so pin.randomConfiguration has finite
    bounds; velocity 1.0 [m/s, rad/s] and effort 1000 are placeholders, not ratings.
  * arm_mount: fixed frame 0.60 m above base_link on the base centre axis, no rotation.
    ARM_MOUNT_HEIGHT = 0.60 m is an assumption (a named parameter: change it here and in the
    base_link visual only).
  * Visual: base_link is a dark grey (0.25 0.25 0.25 1) cylinder from the floor up to the arm
    mount, radius 0.30 m DRAWN, NOT MEASURED; its length is ARM_MOUNT_HEIGHT and its origin half
    of it (test/test_urdf_visuals.py fails if they disagree with arm_mount_joint).
-->
<robot name="xr4000">
  <link name="world"/>

  <joint name="base_planar" type="planar">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-10.0" upper="10.0" velocity="1.0" effort="1000"/>
  </joint>
  <link name="base_link">
    <!-- Visual: the base body, floor to the arm mount (z 0 to ARM_MOUNT_HEIGHT 0.60);
         radius 0.30 drawn, not measured (ROBOTS.md: no published diameter). -->
    <visual>
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.3" length="0.6"/>
      </geometry>
      <material name="xr4000_grey">
        <color rgba="0.25 0.25 0.25 1"/>
      </material>
    </visual>
  </link>

  <!-- ARM_MOUNT_HEIGHT = 0.60 m: assumption, see the header. -->
  <joint name="arm_mount_joint" type="fixed">
    <parent link="base_link"/>
    <child link="arm_mount"/>
    <origin xyz="0 0 0.60" rpy="0 0 0"/>
  </joint>
  <link name="arm_mount"/>
</robot>
