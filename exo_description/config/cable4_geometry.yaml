# Cable geometry of cable4 (paper 002, Sec. II-A and Fig. 1): 6 motors on the shoulder cuff,
# cables 1-4 end on the upper-arm cuff (the three shoulder DoF), cables 5-6 pass through eyelets
# of the upper-arm cuff and end on the forearm cuff (elbow flexion / extension).
#
# Paper 002 gives no coordinates; these values are chosen for a typical adult left arm in the
# frame of cable4.urdf (origin at the shoulder centre, x backward, y up, z outward; upper arm
# l1 = 0.32 m, forearm l2 = 0.26 m). Every point is in the named URDF link's frame [m]; at q = 0
# all link frames are parallel to base_link (upper_arm at the shoulder centre, forearm at the
# elbow, both pointing down -y; "front" is -x, "outer" is +z).
# How the numbers were chosen: an earlier seeded random search over the cuff heights and radii
# and the attachment angles gave a geometry that holds the arm against gravity at most wrist
# points in front of the body (paper 002 Fig. 3) and at both wrist points of paper 002 Sec. V.
# From it: the shoulder-cuff radius was set to 0.14 m (was 0.113 m), the forearm points of cables
# 5 and 6 were moved off the elbow's flexion plane toward the outer side, and a seeded local
# random search (Gaussian steps of 1.2 cm per coordinate on about half of the points, 0.1 rad on
# the motor angles; 31 candidates) minimised the ratio of the largest shoulder-force safety index
# along paper 002's motion x_i -> x_f (4th-order polynomial, 2 s) under `safety` (Eq. 13) to that
# under `min_norm`, with the motors placed by the static-workspace optimiser as
# tests/exo_controller/test_reaction.py does, keeping both paper points holdable at rest with
# more than 2 N of tension margin. Cable 1's attachment was then moved out to 0.055 m from the
# humerus axis (the search had put it inside the arm). Why off the plane: with every elbow-cable
# point in the flexion plane the cables cannot act on the elbow moment normal to the flexion
# axis (the forearm weight's varus/valgus moment, index 2.6 on this motion), which then bounds
# Eq. 13's min-max from below whatever the tensions.
# Figures with this file (x_i -> x_f every 5th of 200 samples): largest shoulder-force index
# min_norm 2.35 -> safety 1.96 (-16 %; with the earlier geometry 1.98 -> 3.76, +90 %), largest
# elbow-force index 3.13 -> 1.79. The motor angles below are where the static-workspace
# optimiser (exo_planner.static_workspace, paper 002 Sec. III-B; MFUV grid 3 x 7 x 7, 20
# restarts) puts them: 144 of 147 grid wrist points holdable (the hand-placed angles
# [0.143, -0.377, 2.634, 1.298, -0.584, 3.494] held 82), as the paper moves the arm only after
# that optimisation. The paper points are held at rest with tensions at least 26 N (x_i) and
# 24 N (x_f) inside their bounds.
#
# To describe your own device, copy this file and pass it to
#   load_robot('/path/cable4.urdf', cable_geometry='/path/my_geometry.yaml').
shoulder_cuff:
  frame: base_link
  # arc resting on the shoulder, 0.039 m above the joint centre, radius 0.14 m;
  # angle 0 = front (axis_a), pi/2 = outward (axis_b), pi = back; negative angles wrap the
  # front end of the arc a little toward the chest, angles above pi the back end
  center_m: [0.0, 0.039, 0.0]
  radius_m: 0.14
  axis_a: [-1.0, 0.0, 0.0]
  axis_b: [0.0, 0.0, 1.0]
# angular positions of the 6 motors on the cuff [rad], motor i drives cable i+1, as placed by
# the static-workspace optimiser (settable: see Robot.with_motor_angles)
motor_angles_rad: [-0.159, 2.196, 2.546, 3.927, 3.618, -0.460]
cables:
  # upper-arm cuff: attachments 0.09-0.145 m below the shoulder centre, 0.055-0.075 m from the
  # humerus axis
  - name: cable_1
    motor: 0
    route:
      - {frame: upper_arm, position_m: [-0.0528, -0.1203, 0.0154]}   # front, a little outer
    tension_min_n: 5.0
    tension_max_n: 150.0
  - name: cable_2
    motor: 1
    route:
      - {frame: upper_arm, position_m: [-0.0747, -0.0909, 0.0060]}   # front
    tension_min_n: 5.0
    tension_max_n: 150.0
  - name: cable_3
    motor: 2
    route:
      - {frame: upper_arm, position_m: [0.0457, -0.1449, 0.0304]}    # back, outer side
    tension_min_n: 5.0
    tension_max_n: 150.0
  - name: cable_4
    motor: 3
    route:
      - {frame: upper_arm, position_m: [-0.0558, -0.1359, 0.0456]}   # front, outer side
    tension_min_n: 5.0
    tension_max_n: 150.0
  # elbow cables: eyelets on the upper-arm cuff (~0.19 m below the shoulder, on stand-offs),
  # anchors on the forearm cuff / a lever behind the elbow, ~0.02 m to the outer side (+z)
  - name: cable_5
    motor: 4
    route:
      - {frame: upper_arm, position_m: [-0.0974, -0.1941, 0.0231]}   # eyelet, front (flexor side)
      - {frame: forearm, position_m: [-0.0570, -0.0867, 0.0191]}     # forearm cuff, front, outer
    tension_min_n: 5.0
    tension_max_n: 100.0
  - name: cable_6
    motor: 5
    route:
      - {frame: upper_arm, position_m: [0.0846, -0.1872, -0.0001]}   # eyelet, back (extensor side)
      - {frame: forearm, position_m: [0.0561, -0.0081, 0.0192]}      # lever behind the elbow, outer
    tension_min_n: 5.0
    tension_max_n: 100.0
