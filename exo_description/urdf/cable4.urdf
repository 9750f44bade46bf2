<?xml version="1.0"?>
<!--
  cable4: the 4-DoF cable-driven upper arm exoskeleton of paper 002 (Mao and Agrawal, Wearable
  Cable-driven Upper Arm Exoskeleton - Motion with Transmitted Joint Force and Moment
  Minimization): three shoulder axes and elbow flexion, driven by 6 cables whose geometry is data
  (config/cable4_geometry.yaml), not part of this file.

  Paper 002 gives neither its base frame (its D-H Table I is garbled) nor lengths and masses, so
  this model is chosen and documented:
  Frame: origin at the centre of the (left) shoulder joint, y up, z outward along the shoulder
  (lateral), as in rehab4; right-handed, so x points backward (posterior). In this frame the wrist
  points of paper 002 Sec. V, x_i = (-0.4731, -0.1698, 0.2536) m and x_f = (-0.4321, -0.2044,
  0.3156) m, lie in front of the body, 0.17-0.20 m below the shoulder and somewhat to the side:
  the most frequently used volume. Gravity is (0, -9.81, 0) (set by the model API).
  Joints (q = 0: arm hanging down, -y): the shoulder as flexion, then abduction, then humeral
  rotation, so that the shoulder's gimbal singularity (rotation axis aligned with the flexion
  axis) lies at 90 deg of abduction, away from the reaching workspace in front of the body:
    shoulder_flexion   about -z (lateral axis), + moves the arm forward:       [-40, 150] deg
    shoulder_abduction about -x (forward axis), + moves the arm outward:       [-30, 120] deg
    shoulder_rotation  about -y (upper arm, shoulder to elbow), + = internal:  [-70, 90] deg
    elbow_flexion      about -z at the elbow, + bends the forearm forward:     [0, 140] deg
  Segments: typical adult (Winter, Biomechanics and Motor Control of Human Movement, 4th ed.,
  Table 4.1, for a 75 kg, 1.75 m subject): upper arm l1 = 0.32 m (0.186 H), forearm to the wrist
  l2 = 0.26 m (0.146 H). Upper arm 2.1 kg (0.028 M), centre of mass 0.436 l1 = 0.14 m from the
  shoulder, radius of gyration 0.322 l1; forearm and hand 1.65 kg (0.022 M), centre of mass
  0.682 l2 = 0.177 m from the elbow, radius of gyration 0.468 l2. Each cuff adds 0.2 kg (upper
  arm) and 0.15 kg (forearm) at the segment's centre of mass: 2.3 kg and 1.8 kg. Axial inertias
  from a radius of gyration of 0.04 m and 0.03 m. The human shoulder is a ball joint and the
  three angles only parametrise it, so the two intermediate shoulder links have no physical mass;
  they carry 0.01 kg and 0.001 kg m^2 at the shoulder centre (which never moves: no gravity
  torque) so that the mass matrix stays positive definite, and usefully conditioned, at the
  parametrisation's gimbal lock (upper arm along the flexion axis, 90 deg abduction).
  Velocity 3 rad/s; effort 30 N m (shoulder), 15 N m (elbow): more than twice the largest gravity
  torque (12 N m at the shoulder, 3.1 N m at the elbow). The cables' tension limits
  (cable4_geometry.yaml) bound what is reachable in practice.
-->
<robot name="cable4">
  <link name="base_link"/>

  <joint name="shoulder_flexion" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.6981317007977318" upper="2.6179938779914944" velocity="3.0" effort="30.0"/>
  </joint>
  <link name="shoulder_link_1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>

  <joint name="shoulder_abduction" type="revolute">
    <parent link="shoulder_link_1"/>
    <child link="shoulder_link_2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-0.5235987755982988" upper="2.0943951023931953" velocity="3.0" effort="30.0"/>
  </joint>
  <link name="shoulder_link_2">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>

  <joint name="shoulder_rotation" type="revolute">
    <parent link="shoulder_link_2"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.2217304763960306" upper="1.5707963267948966" velocity="3.0" effort="30.0"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0 -0.14 0" rpy="0 0 0"/>
      <mass value="2.3"/>
      <inertia ixx="0.0244" ixy="0" ixz="0" iyy="0.0037" iyz="0" izz="0.0244"/>
    </inertial>
  </link>

  <joint name="elbow_joint" type="fixed">
    <parent link="upper_arm"/>
    <child link="elbow"/>
    <origin xyz="0 -0.32 0" rpy="0 0 0"/>
  </joint>
  <link name="elbow"/>

  <joint name="elbow_flexion" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0 -0.32 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0.0" upper="2.443460952792061" velocity="3.0" effort="15.0"/>
  </joint>
  <link name="forearm">
    <inertial>
      <origin xyz="0 -0.177 0" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.0267" ixy="0" ixz="0" iyy="0.0016" iyz="0" izz="0.0267"/>
    </inertial>
  </link>

  <joint name="end_point_joint" type="fixed">
    <parent link="forearm"/>
    <child link="end_point"/>
    <origin xyz="0 -0.26 0" rpy="0 0 0"/>
  </joint>
  <link name="end_point"/>
</robot>
