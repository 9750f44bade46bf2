<?xml version="1.0"?>
<!--
  rehab4: the 4-DoF upper-limb rehabilitation exoskeleton of paper 001 (Flexible Control Strategy
  for Upper-Limb Rehabilitation Exoskeleton Based on Virtual Spring Damper Hypothesis, Sec. 3.1).

  Frame (paper 001, Fig. 8): origin O at the centre of shoulder joint-1, x to the front
  (perpendicular to the coronal plane), y up (perpendicular to the ground), z outward along the
  shoulder: a right arm. Gravity is (0, -9.81, 0) (set by the model API).
  Joints: q1 about OX, q2 about the new OZ1, q3 about OA (the upper arm, pointing from the
  shoulder O to the elbow A), q4 elbow flexion in the plane OAB. At q = 0 the arm hangs down
  (-y). With l1 = 0.30 m and l2 = 0.35 m the elbow A is Eq. 11 and the wrist B is Eq. 12:
      x_A = l1 s2, y_A = -l1 c2 c1, z_A = -l1 c2 s1
      x_B = (l1 + l2 c4) s2 + l2 s4 c3 c2
      y_B = -(l1 + l2 c4) c2 c1 + l2 s4 c3 s2 c1 - l2 s4 s3 s1
      z_B = -(l1 + l2 c4) c2 s1 + l2 s4 c3 s2 s1 + l2 s4 s3 c1
  i.e. B = Rx(q1) Rz(q2) R(-y, q3) [A0 + Rz(q4) (B0 - A0)], A0 = (0, -l1, 0), B0 = (0, -l1-l2, 0).

  Masses (Assumption 1): m1 = 4 kg concentrated at the elbow joint-4, m2 = 3 kg at the wrist
  joint-5. The point masses get the small inertia of a sphere of radius 0.05 m (2/5 m r^2, about
  an arm segment's inertia about its own axis), so the mass matrix stays positive definite and
  reasonably conditioned where the point-mass model is singular (at q4 = 0 both masses lie on the
  q3 axis; near q2 = 90 deg the q1 and q3 axes align); gravity and potential energy depend only on
  the centres of mass and are exactly those of Assumption 1. The rotating brackets of joints 1
  and 2 (not part of the arm masses of Assumption 1) are 0.5 kg each with a radius of gyration of
  0.1 m, centred on the origin O; O never moves, so they add inertia but no gravity torque, and U
  stays m1 g y_A + m2 g y_B.

  Joint ranges (Table 2), signs from Eqs. 11-12 and Sec. 4.1 (q1 = -30 deg and -60 deg abduct
  the arm, i.e. move A to +z):
    shoulder_abduction q1: abduction 0-100 deg is q1 < 0, adduction 0-20 deg is q1 > 0: [-100, 20] deg
    shoulder_flexion   q2: flexion 0-150 deg is q2 > 0 (A to +x), extension 0-20 deg: [-20, 150] deg
    shoulder_rotation  q3: external 0-75 deg is q3 > 0 (forearm of a bent elbow outward, +z),
                           internal 0-45 deg: [-45, 75] deg
    elbow_flexion      q4: flexion 0-135 deg: [0, 135] deg
  Velocity 3 rad/s; effort 60 N m (shoulder abduction and flexion), 30 N m (rotation, elbow):
  at least twice the largest gravity torque (31 N m at the shoulder, 10.3 N m at the elbow).
-->
<robot name="rehab4">
  <link name="base_link"/>

  <joint name="shoulder_abduction" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.7453292519943295" upper="0.3490658503988659" velocity="3.0" effort="60.0"/>
  </joint>
  <link name="shoulder_link_1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/>
    </inertial>
  </link>

  <joint name="shoulder_flexion" type="revolute">
    <parent link="shoulder_link_1"/>
    <child link="shoulder_link_2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.3490658503988659" upper="2.6179938779914944" velocity="3.0" effort="60.0"/>
  </joint>
  <link name="shoulder_link_2">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/>
    </inertial>
  </link>

  <joint name="shoulder_rotation" type="revolute">
    <parent link="shoulder_link_2"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.7853981633974483" upper="1.3089969389957472" velocity="3.0" effort="30.0"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <!-- m1 = 4 kg at the elbow A -->
      <origin xyz="0 -0.30 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/>
    </inertial>
  </link>

  <joint name="elbow_joint" type="fixed">
    <parent link="upper_arm"/>
    <child link="elbow"/>
    <origin xyz="0 -0.30 0" rpy="0 0 0"/>
  </joint>
  <link name="elbow"/>

  <joint name="elbow_flexion" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0 -0.30 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="2.356194490192345" velocity="3.0" effort="30.0"/>
  </joint>
  <link name="forearm">
    <inertial>
      <!-- m2 = 3 kg at the wrist B -->
      <origin xyz="0 -0.35 0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/>
    </inertial>
  </link>

  <joint name="end_point_joint" type="fixed">
    <parent link="forearm"/>
    <child link="end_point"/>
    <origin xyz="0 -0.35 0" rpy="0 0 0"/>
  </joint>
  <link name="end_point"/>
</robot>
