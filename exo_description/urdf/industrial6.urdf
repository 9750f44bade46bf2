<?xml version="1.0"?>
<!--
  industrial6: the 6-DoF industrial upper-limb exoskeleton of paper 000 (Zeroing Dynamics Method for
  Motion Control of Industrial Upper-limb Exoskeleton System with Minimal Potential Energy Modulation).

  Kinematics: standard D-H, T_i = Rz(theta_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i), as the six
  matrices of paper 000 Eq. 1:
      i   a [m]    alpha      d [m]     offset
      1   0       -pi/2       0         0
      2   0       -pi/2       0        -pi/2
      3   0       -pi/2       0.3109   -pi/2   (Eq. 1 uses theta3 - pi/2; Table 1 prints +pi/2.
                                                We follow Eq. 1: the paper's potential energy U
                                                is only reproduced with -pi/2.)
      4   0       +pi/2       0         0      (Table 1, alpha4 = +pi/2. The printed T(theta4) of
                                                Eq. 1 has its third column negated, which makes it
                                                a reflection (det = -1), not a rigid motion; with
                                                alpha4 = +pi/2 the direction of link 2 has the
                                                vertical component cos2 sin3 sin4 - sin2 cos4 that
                                                the paper's U uses.)
      5   0       +pi/2       0.2635   +pi/2
      6   0.1      0          0        +pi/2
  Each revolute joint joint_i turns about z of D-H frame i-1; the fixed joint dh_i adds
  Tz(d_i) Tx(a_i) Rx(alpha_i), so link_i is D-H frame i and end_point is the origin of frame 6.

  Gravity acts along -z of base_link (set by the model API), so the potential energy has the
  form of the paper's U (Sec. 2.1): U = -m1 g Lc1 sin(theta2) + m2 g (Lc2 b - L1 sin(theta2))
  + m3 g (Lc3 (sin(theta6) a + cos(theta6) b) + L2 b - L1 sin(theta2)), with
  b = cos2 sin3 sin4 - sin2 cos4 and a = cos2 sin3 cos4 sin5 + sin2 sin4 sin5 - cos2 cos3 cos5
  (the extracted text prints the m3 term with a leading minus sign; with that sign the m3 and m1
  terms would disagree on the sign of -L1 sin(theta2), so we read it as +).

  Masses (not given by the paper; chosen, "mass near the proximal joints" as Sec. 2.1 says):
    paper link 1 = upper arm, segment d3 = L1 = 0.3109 m along z2: m1 = 3.0 kg, Lc1 = 0.10 m
    paper link 2 = forearm,   segment d5 = L2 = 0.2635 m along z4: m2 = 2.0 kg, Lc2 = 0.08 m
    paper link 3 = hand/tool, segment a6 = L3 = 0.1 m along x6:    m3 = 1.0 kg, Lc3 = 0.04 m
  m1 is carried by link_3 (2.8 kg, turns with the humeral rotation joint_3) plus the small
  gimbal link_2 (0.2 kg); both centres of mass sit on the joint_3 axis at Lc1, so together they
  are the paper's m1 at Lc1. Likewise m2 = link_5 (1.8 kg) + gimbal link_4 (0.2 kg) at Lc2 on the
  joint_5 axis, and m3 = link_6 (1.0 kg). The gimbal link_1 (0.2 kg) sits at the base origin,
  which stays at height 0. Hence the model's potential energy equals the paper's U exactly.
  Inertias: links 3, 5, 6 as solid cylinders (radius 0.04, 0.035, 0.03 m) about their centre of
  mass; the gimbal links (motor housings) 0.001 kg m^2 about every axis (radius of gyration
  0.07 m), which keeps the mass matrix positive definite and usefully conditioned at the wrist's
  and shoulder's aligned-axis configurations (smallest eigenvalue >= 7e-4 kg m^2 over 2000
  random configurations, instead of 7e-5 with point-like gimbals).

  Limits (not given by the paper; chosen): +-170 deg on every joint, 2.5 rad/s; effort 40 N m
  (joints 1-3), 20 N m (joints 4-5), 5 N m (joint 6), at least twice the largest gravity torque
  (about 17 N m at joint 2, 4.5 N m at joint 4, 0.4 N m at joint 6).
-->
<robot name="industrial6">
  <link name="base_link"/>

  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1_rot"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="2.5" effort="40.0"/>
  </joint>
  <link name="link_1_rot"/>
  <joint name="dh_1" type="fixed">
    <parent link="link_1_rot"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
  </joint>
  <link name="link_1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>

  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2_rot"/>
    <origin xyz="0 0 0" rpy="0 0 -1.5707963267948966"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="2.5" effort="40.0"/>
  </joint>
  <link name="link_2_rot"/>
  <joint name="dh_2" type="fixed">
    <parent link="link_2_rot"/>
    <child link="link_2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
  </joint>
  <link name="link_2">
    <inertial>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>

  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3_rot"/>
    <origin xyz="0 0 0" rpy="0 0 -1.5707963267948966"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="2.5" effort="40.0"/>
  </joint>
  <link name="link_3_rot"/>
  <joint name="dh_3" type="fixed">
    <parent link="link_3_rot"/>
    <child link="link_3"/>
    <origin xyz="0 0 0.3109" rpy="-1.5707963267948966 0 0"/>
  </joint>
  <link name="link_3">
    <!-- upper arm: centre of mass on the joint_3 axis, Lc1 = 0.10 m from the shoulder, i.e.
         d3 - Lc1 = 0.2109 m back along z2 (z2 is +y of this frame) -->
    <inertial>
      <origin xyz="0 0.2109 0" rpy="0 0 0"/>
      <mass value="2.8"/>
      <inertia ixx="0.02367" ixy="0" ixz="0" iyy="0.00224" iyz="0" izz="0.02367"/>
    </inertial>
  </link>

  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4_rot"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="2.5" effort="20.0"/>
  </joint>
  <link name="link_4_rot"/>
  <joint name="dh_4" type="fixed">
    <parent link="link_4_rot"/>
    <child link="link_4"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
  </joint>
  <link name="link_4">
    <inertial>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>

  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5_rot"/>
    <origin xyz="0 0 0" rpy="0 0 1.5707963267948966"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="2.5" effort="20.0"/>
  </joint>
  <link name="link_5_rot"/>
  <joint name="dh_5" type="fixed">
    <parent link="link_5_rot"/>
    <child link="link_5"/>
    <origin xyz="0 0 0.2635" rpy="1.5707963267948966 0 0"/>
  </joint>
  <link name="link_5">
    <!-- forearm: centre of mass on the joint_5 axis, Lc2 = 0.08 m from the elbow, i.e.
         d5 - Lc2 = 0.1835 m back along z4 (z4 is +y of this frame) -->
    <inertial>
      <origin xyz="0 -0.1835 0" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.01097" ixy="0" ixz="0" iyy="0.0011" iyz="0" izz="0.01097"/>
    </inertial>
  </link>

  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6_rot"/>
    <origin xyz="0 0 0" rpy="0 0 1.5707963267948966"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="2.5" effort="5.0"/>
  </joint>
  <link name="link_6_rot"/>
  <joint name="dh_6" type="fixed">
    <parent link="link_6_rot"/>
    <child link="link_6"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
  </joint>
  <link name="link_6">
    <!-- hand/tool: centre of mass Lc3 = 0.04 m from the wrist along x6, i.e. a6 - Lc3 = 0.06 m
         back from the end point -->
    <inertial>
      <origin xyz="-0.06 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.00045" ixy="0" ixz="0" iyy="0.00106" iyz="0" izz="0.00106"/>
    </inertial>
  </link>

  <joint name="end_point_joint" type="fixed">
    <parent link="link_6"/>
    <child link="end_point"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="end_point"/>
</robot>
