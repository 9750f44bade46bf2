# Cable geometry of cable4 (paper 002, Sec. II-A and Fig. 1): 6 motors on the shoulder cuff,
# cables 1-4 end on the upper-arm cuff (the three shoulder DoF), cables 5-6 pass through eyelets
# of the upper-arm cuff and end on the forearm cuff (elbow flexion / extension).
#
# Paper 002 gives no coordinates; these values are chosen for a typical adult left arm in the
# frame of cable4.urdf (origin at the shoulder centre, x backward, y up, z outward; upper arm
# l1 = 0.32 m, forearm l2 = 0.26 m). Every point is in the named URDF link's frame [m]; at q = 0
# all link frames are parallel to base_link (upper_arm at the shoulder centre, forearm at the
# elbow, both pointing down -y; "front" is -x, "outer" is +z).
# How the numbers were chosen: the upper-arm cuff, the elbow eyelets and the forearm points along
# the arm come from a random search (seeded, 200 trials) over cuff height and radius, cuff
# positions along the arm, attachment angles around the arm and motor angles, maximising the share
# of 160 wrist points in front of the body (the most frequently used volume, paper 002 Fig. 3)
# where gravity can be held with tensions in [tension_min_n, tension_max_n] (a linear program,
# paper 002 Eq. 5), with a bonus for the two wrist points of paper 002 Sec. V. Three changes were
# then made so that, as in paper 002 Sec. V, the shoulder force is the reaction the min-max
# allocation of Eq. 13 (`safety`) lowers along the paper's motion x_i -> x_f:
# - the forearm points of cables 5 and 6 sit 0.04 m to the outer side (z) of the elbow's flexion
#   plane. With all elbow-cable points in that plane the cables cannot act on the elbow moment
#   normal to the flexion axis (the varus/valgus moment of the forearm's weight, index about 2.6
#   at 1 N m critical), which then bounds Eq. 13's min-max from below and leaves the shoulder
#   force unconstrained; off the plane the elbow cables carry part of that moment.
# - the shoulder-cuff radius is 0.14 m (was 0.113 m): the motors spread wider around the shoulder,
#   the cables pull in more varied directions and the tensions' nullspace can lower the resultant
#   on the shoulder.
# - the motor angles below keep each motor on its cable's side (front cables in front, back
#   cables behind) and maximise the static tension margin at the two paper points (search over
#   3000 random placements at least 0.3 rad apart on [-pi/4, 5 pi/4]).
# Figures with this file (200-sample paper motion; motors placed by the static-workspace optimiser
# as in tests/exo_controller/test_reaction.py): max shoulder-force index min_norm 2.34 ->
# safety 1.97 (-16 %; 2.46 -> 2.60, +6 %, with the previous geometry), max of all indices
# 5.80 -> 1.97. The paper points are held at rest with a margin of 36 N (tensions at least 36 N
# inside their bounds) with the motor angles below.
#
# To describe your own device, copy this file and pass it to
#   load_robot('/path/cable4.urdf', cable_geometry='/path/my_geometry.yaml').
shoulder_cuff:
  frame: base_link
  # arc resting on the shoulder, 0.039 m above the joint centre, radius 0.14 m;
  # angle 0 = front (axis_a), pi/2 = outward (axis_b), pi = back; negative angles wrap the
  # front end of the arc a little toward the chest
  center_m: [0.0, 0.039, 0.0]
  radius_m: 0.14
  axis_a: [-1.0, 0.0, 0.0]
  axis_b: [0.0, 0.0, 1.0]
# angular positions of the 6 motors on the cuff [rad], motor i drives cable i+1
# (settable: paper 002 Sec. III-B optimises them; see Robot.with_motor_angles)
motor_angles_rad: [0.09, -0.303, 2.495, 1.216, -0.647, 3.454]
cables:
  # upper-arm cuff: ring of radius 0.067 m around the humerus, 0.127 m below the shoulder centre
  - name: cable_1
    motor: 0
    route:
      - {frame: upper_arm, position_m: [-0.055, -0.127, 0.039]}   # front, outer side
    tension_min_n: 5.0
    tension_max_n: 150.0
  - name: cable_2
    motor: 1
    route:
      - {frame: upper_arm, position_m: [-0.067, -0.127, 0.002]}   # front
    tension_min_n: 5.0
    tension_max_n: 150.0
  - name: cable_3
    motor: 2
    route:
      - {frame: upper_arm, position_m: [0.060, -0.127, 0.030]}    # back, outer side
    tension_min_n: 5.0
    tension_max_n: 150.0
  - name: cable_4
    motor: 3
    route:
      - {frame: upper_arm, position_m: [-0.053, -0.127, 0.041]}   # front, outer side
    tension_min_n: 5.0
    tension_max_n: 150.0
  # elbow cables: eyelet on the upper-arm cuff (0.181 m below the shoulder), anchor on the forearm
  # cuff / behind the elbow, 0.04 m to the outer side (+z) of the flexion plane
  - name: cable_5
    motor: 4
    route:
      - {frame: upper_arm, position_m: [-0.063, -0.181, 0.0]}    # eyelet, front (flexor side)
      - {frame: forearm, position_m: [-0.047, -0.110, 0.040]}    # forearm cuff, front, outer
    tension_min_n: 5.0
    tension_max_n: 100.0
  - name: cable_6
    motor: 5
    route:
      - {frame: upper_arm, position_m: [0.063, -0.181, 0.0]}     # eyelet, back (extensor side)
      - {frame: forearm, position_m: [0.064, 0.002, 0.040]}      # lever behind the elbow, outer
    tension_min_n: 5.0
    tension_max_n: 100.0
