<?xml version="1.0"?>
<!--
  KUKA LWR 4+ (7 DOF): kinematics, limits, placeholder inertials and visuals that are simple
  primitives (cylinders) drawn at the link dimensions; no meshes.

  Source of every number: /work/shared/robots/ROBOTS.md, "KUKA LWR 4+" (high confidence).
  * Joint origins: all on the parent's z axis at q = 0, rpy = 0; A1 0.11, A2 0.2005, E1 0.20,
    A3 0.20, A4 0.20, A5 0.19 [m]. A6 sits at the wrist point (origin 0) and the flange is
    0.078 m beyond it, so the segment lengths are 0.3105 / 0.40 / 0.39 / 0.078 [m] and the flange
    at q = 0 is at (0, 0, 1.1785) [m]. Matches the standard DH of ROBOTS.md (tested to 1e-10).
  * Position limits: ROBOTS.md table, +-170 / +-120 deg alternating.
  * Velocity limits: the LWR 4+ set of the ROBOTS.md table, 112.5 deg/s everywhere except
    A4 180 deg/s (the same values as kuka-isir/rtt_lwr lwr_description/urdf/lwr.urdf.xacro).
    NOT the older LWR 4 set (110, 110, 128, 128, 204, 184, 184 deg/s) that ROBOTS.md also names.
  * Effort limits: the LWR 4+ set of the ROBOTS.md table, 176, 176, 100, 100, 100, 38, 38 [Nm]
    (the other published set is 200, 200, 100, 100, 100, 30, 30 Nm).
  * Masses: ROBOTS.md (CAD-derived). Centres of mass (mid-segment) and inertia tensors (solid
    sphere, r = 0.05 m: I = 0.001 * m) are placeholders: no source, do not use for dynamics.
  * Visuals: one cylinder per link with a segment, from the link's joint origin to the next joint's
    origin (its own z axis), so the drawing follows the kinematics; link_6 (A5 to A6, length 0) has
    none. Radii are DRAWN, NOT MEASURED (ROBOTS.md gives no diameters; the arm is roughly
    0.12-0.13 m across): base 0.07, links 1-5 0.06, link_7 0.035 [m]. The flange is a disk of
    radius 0.04, 0.01 thick, whose top face is the flange frame (drawn). KUKA orange 1 0.4 0 1,
    flange dark grey 0.3 0.3 0.3 1.
  Radians: 170 deg = 2.9670597283903604, 120 deg = 2.0943951023931953,
  112.5 deg/s = 1.9634954084936207 rad/s, 180 deg/s = 3.141592653589793 rad/s.
-->
<robot name="lwr4">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.055"/>
      <mass value="1.210"/>
      <inertia ixx="0.00121" iyy="0.00121" izz="0.00121" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <!-- Visual: base to A1, z 0 to 0.11; radius 0.07 drawn, not measured. -->
    <visual>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.07" length="0.11"/>
      </geometry>
      <material name="kuka_orange">
        <color rgba="1 0.4 0 1"/>
      </material>
    </visual>
  </link>

  <!-- A1: ROBOTS.md origin z 0.11, axis +z, +-170 deg, 112.5 deg/s, 176 Nm -->
  <joint name="a1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.11" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="1.9634954084936207" effort="176"/>
  </joint>
  <link name="link_1">
    <inertial>
      <origin xyz="0 0 0.10"/>
      <mass value="2.303"/>
      <inertia ixx="0.002303" iyy="0.002303" izz="0.002303" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <!-- Visual: A1 to A2, z 0 to 0.2005; radius 0.06 drawn (arm ~0.12 m across). -->
    <visual>
      <origin xyz="0 0 0.10025" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.06" length="0.2005"/>
      </geometry>
      <material name="kuka_orange">
        <color rgba="1 0.4 0 1"/>
      </material>
    </visual>
  </link>

  <!-- A2: ROBOTS.md origin z 0.2005, axis -y, +-120 deg, 112.5 deg/s, 176 Nm -->
  <joint name="a2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0 0 0.2005" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="1.9634954084936207" effort="176"/>
  </joint>
  <link name="link_2">
    <inertial>
      <origin xyz="0 0 0.10"/>
      <mass value="2.303"/>
      <inertia ixx="0.002303" iyy="0.002303" izz="0.002303" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <!-- Visual: A2 to E1, z 0 to 0.20; radius 0.06 drawn. -->
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.06" length="0.2"/>
      </geometry>
      <material name="kuka_orange">
        <color rgba="1 0.4 0 1"/>
      </material>
    </visual>
  </link>

  <!-- E1: ROBOTS.md origin z 0.20, axis +z, +-170 deg, 112.5 deg/s, 100 Nm -->
  <joint name="e1" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 0.20" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="1.9634954084936207" effort="100"/>
  </joint>
  <link name="link_3">
    <inertial>
      <origin xyz="0 0 0.10"/>
      <mass value="2.303"/>
      <inertia ixx="0.002303" iyy="0.002303" izz="0.002303" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <!-- Visual: E1 to A3, z 0 to 0.20; radius 0.06 drawn. -->
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.06" length="0.2"/>
      </geometry>
      <material name="kuka_orange">
        <color rgba="1 0.4 0 1"/>
      </material>
    </visual>
  </link>

  <!-- A3: ROBOTS.md origin z 0.20, axis +y, +-120 deg, 112.5 deg/s, 100 Nm -->
  <joint name="a3" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0 0 0.20" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="1.9634954084936207" effort="100"/>
  </joint>
  <link name="link_4">
    <inertial>
      <origin xyz="0 0 0.10"/>
      <mass value="2.303"/>
      <inertia ixx="0.002303" iyy="0.002303" izz="0.002303" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <!-- Visual: A3 to A4, z 0 to 0.20; radius 0.06 drawn. -->
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.06" length="0.2"/>
      </geometry>
      <material name="kuka_orange">
        <color rgba="1 0.4 0 1"/>
      </material>
    </visual>
  </link>

  <!-- A4: ROBOTS.md origin z 0.20, axis +z, +-170 deg, 180 deg/s, 100 Nm -->
  <joint name="a4" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0 0 0.20" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="3.141592653589793" effort="100"/>
  </joint>
  <link name="link_5">
    <inertial>
      <origin xyz="0 0 0.095"/>
      <mass value="1.601"/>
      <inertia ixx="0.001601" iyy="0.001601" izz="0.001601" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <!-- Visual: A4 to A5 (wrist point), z 0 to 0.19; radius 0.06 drawn. -->
    <visual>
      <origin xyz="0 0 0.095" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.06" length="0.19"/>
      </geometry>
      <material name="kuka_orange">
        <color rgba="1 0.4 0 1"/>
      </material>
    </visual>
  </link>

  <!-- A5: ROBOTS.md origin z 0.19, axis -y, +-120 deg, 112.5 deg/s, 38 Nm -->
  <joint name="a5" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0 0 0.19" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="1.9634954084936207" effort="38"/>
  </joint>
  <link name="link_6">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="1.493"/>
      <inertia ixx="0.001493" iyy="0.001493" izz="0.001493" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <!-- A6: at the wrist point (origin 0), axis +z, +-170 deg, 112.5 deg/s, 38 Nm -->
  <joint name="a6" type="revolute">
    <parent link="link_6"/>
    <child link="link_7"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="1.9634954084936207" effort="38"/>
  </joint>
  <link name="link_7">
    <inertial>
      <origin xyz="0 0 0.039"/>
      <mass value="0.109"/>
      <inertia ixx="0.000109" iyy="0.000109" izz="0.000109" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <!-- Visual: wrist point to flange, z 0 to 0.078; radius 0.035 drawn (< the flange disk). -->
    <visual>
      <origin xyz="0 0 0.039" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.035" length="0.078"/>
      </geometry>
      <material name="kuka_orange">
        <color rgba="1 0.4 0 1"/>
      </material>
    </visual>
  </link>

  <!-- Tool flange: ROBOTS.md "A6 0.078 to the flange". -->
  <joint name="flange_joint" type="fixed">
    <parent link="link_7"/>
    <child link="flange"/>
    <origin xyz="0 0 0.078" rpy="0 0 0"/>
  </joint>
  <link name="flange">
    <!-- Visual: flange disk, z -0.01 to 0 (top face = flange frame); radius 0.04 drawn. -->
    <visual>
      <origin xyz="0 0 -0.005" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.04" length="0.01"/>
      </geometry>
      <material name="flange_grey">
        <color rgba="0.3 0.3 0.3 1"/>
      </material>
    </visual>
  </link>
</robot>
