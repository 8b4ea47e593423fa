<?xml version="1.0"?>
<!--
  Mitsubishi PA10-7C (7 DOF), length set B (the second published set; kept for comparison, not the default).
  Kinematics, limits, placeholder inertials and visuals that are simple primitives (cylinders)
  drawn at the link dimensions; no meshes.

  Source of every number: /work/shared/robots/ROBOTS.md, "Mitsubishi PA10-7C" (medium confidence).
  * Segments [m]: base to S2 0.315, S2 to E1 0.45, E1 to W1 0.5, W1 to flange 0.08.
    Axes alternate z, y, z, y, z, y, z. The roll joints S1, S3, E2, W2 are placed at the preceding
    pitch joint (S1 at the base origin): anywhere on their axis gives the same kinematics.
    Flange at q = 0: (0, 0, 1.345) [m]. Standard DH: a = 0,
    d = [0.315, 0, 0.45, 0, 0.5, 0, 0.08], alpha = [-pi/2, pi/2, -pi/2, pi/2, -pi/2, pi/2, 0]
    (tested to 1e-10).
  * Position limits [deg]: S1 +-177, S2 +-94 (some sources +-91), S3 +-174, E1 +-137, E2 +-255,
    W1 +-165, W2 +-255.
  * Velocity limits: WORKING ASSUMPTION, no primary source found (ROBOTS.md): S1, S2 1 rad/s;
    S3, E1 2 rad/s; E2, W1, W2 2 pi rad/s.
  * Effort limits: the torque clamp of one lab controller (ROBOTS.md), 200, 200, 80, 80, 15, 15,
    10 [Nm]; not a manufacturer rating.
  * Masses [kg]: ROBOTS.md, base 3.04, links 9.78, 8.41, 3.52, 4.31, 3.45, 1.46, 0.24. Centres of
    mass (mid-segment) and inertia tensors (solid sphere, r = 0.05 m: I = 0.001 * m) are
    placeholders: no source, do not use for dynamics.
  * Visuals: one cylinder per link with a segment, from the link's joint origin to the next joint's
    origin (its own z axis), so the drawing follows the kinematics: link_1 (base to S2, 0.315, also
    stands for the base), link_3, link_5, link_7; base_link and the roll-joint links 2, 4, 6
    (length 0) have none. Radii are DRAWN, NOT MEASURED (ROBOTS.md gives no diameters):
    0.07, 0.06, 0.05, 0.035 [m] from the shoulder out. The flange is a disk of radius 0.04,
    0.01 thick, whose top face is the flange frame (drawn). Light grey 0.9 0.9 0.9 1, flange dark
    grey 0.3 0.3 0.3 1.
-->
<robot name="pa10_7c_set_b">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="3.04"/>
      <inertia ixx="0.00304" iyy="0.00304" izz="0.00304" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <!-- S1: origin z 0, axis +z, +-177 deg, 1 rad/s (assumed), 200 Nm (lab clamp) -->
  <joint name="s1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0892327760299634" upper="3.0892327760299634" velocity="1.0" effort="200"/>
  </joint>
  <link name="link_1">
    <inertial>
      <origin xyz="0 0 0.1575"/>
      <mass value="9.78"/>
      <inertia ixx="0.00978" iyy="0.00978" izz="0.00978" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <!-- Visual: base to S2 (covers the base), z 0 to 0.315; radius 0.07 drawn, not measured. -->
    <visual>
      <origin xyz="0 0 0.1575" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.07" length="0.315"/>
      </geometry>
      <material name="pa10_white">
        <color rgba="0.9 0.9 0.9 1"/>
      </material>
    </visual>
  </link>

  <!-- S2: origin z 0.315, axis +y, +-94 deg, 1 rad/s (assumed), 200 Nm (lab clamp) -->
  <joint name="s2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0 0 0.315" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.6406094968746698" upper="1.6406094968746698" velocity="1.0" effort="200"/>
  </joint>
  <link name="link_2">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="8.41"/>
      <inertia ixx="0.00841" iyy="0.00841" izz="0.00841" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <!-- S3: origin z 0, axis +z, +-174 deg, 2 rad/s (assumed), 80 Nm (lab clamp) -->
  <joint name="s3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.036872898470133" upper="3.036872898470133" velocity="2.0" effort="80"/>
  </joint>
  <link name="link_3">
    <inertial>
      <origin xyz="0 0 0.225"/>
      <mass value="3.52"/>
      <inertia ixx="0.00352" iyy="0.00352" izz="0.00352" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <!-- Visual: S2 to E1, z 0 to 0.45; radius 0.06 drawn. -->
    <visual>
      <origin xyz="0 0 0.225" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.06" length="0.45"/>
      </geometry>
      <material name="pa10_white">
        <color rgba="0.9 0.9 0.9 1"/>
      </material>
    </visual>
  </link>

  <!-- E1: origin z 0.45, axis +y, +-137 deg, 2 rad/s (assumed), 80 Nm (lab clamp) -->
  <joint name="e1" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0 0 0.45" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3911010752322315" upper="2.3911010752322315" velocity="2.0" effort="80"/>
  </joint>
  <link name="link_4">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="4.31"/>
      <inertia ixx="0.00431" iyy="0.00431" izz="0.00431" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <!-- E2: origin z 0, axis +z, +-255 deg, 2 pi rad/s (assumed), 15 Nm (lab clamp) -->
  <joint name="e2" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.4505895925855405" upper="4.4505895925855405" velocity="6.283185307179586" effort="15"/>
  </joint>
  <link name="link_5">
    <inertial>
      <origin xyz="0 0 0.25"/>
      <mass value="3.45"/>
      <inertia ixx="0.00345" iyy="0.00345" izz="0.00345" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <!-- Visual: E1 to W1, z 0 to 0.5; radius 0.05 drawn. -->
    <visual>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.05" length="0.5"/>
      </geometry>
      <material name="pa10_white">
        <color rgba="0.9 0.9 0.9 1"/>
      </material>
    </visual>
  </link>

  <!-- W1: origin z 0.5, axis +y, +-165 deg, 2 pi rad/s (assumed), 15 Nm (lab clamp) -->
  <joint name="w1" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.8797932657906435" upper="2.8797932657906435" velocity="6.283185307179586" effort="15"/>
  </joint>
  <link name="link_6">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="1.46"/>
      <inertia ixx="0.00146" iyy="0.00146" izz="0.00146" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <!-- W2: origin z 0, axis +z, +-255 deg, 2 pi rad/s (assumed), 10 Nm (lab clamp) -->
  <joint name="w2" type="revolute">
    <parent link="link_6"/>
    <child link="link_7"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.4505895925855405" upper="4.4505895925855405" velocity="6.283185307179586" effort="10"/>
  </joint>
  <link name="link_7">
    <inertial>
      <origin xyz="0 0 0.04"/>
      <mass value="0.24"/>
      <inertia ixx="0.00024" iyy="0.00024" izz="0.00024" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <!-- Visual: W1 to flange, z 0 to 0.08; radius 0.035 drawn (< the flange disk). -->
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.035" length="0.08"/>
      </geometry>
      <material name="pa10_white">
        <color rgba="0.9 0.9 0.9 1"/>
      </material>
    </visual>
  </link>

  <!-- Tool flange: W1 to flange 0.08 m (set B). -->
  <joint name="flange_joint" type="fixed">
    <parent link="link_7"/>
    <child link="flange"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/>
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
