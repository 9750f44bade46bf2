# EPOS4 drive table for the rehab4 robot (paper 001: shoulder x3 + elbow, torque control (CST) for the VSDH law).
#
# A typical maxon set-up, chosen (not measured): numbers to replace with your own from the motor,
# gear and encoder datasheets and the drives' DIP switches. Units are SI at the output
# (rad, rad/s, N m; cables m, m/s, N) unless the key says otherwise.
#   node_id               CANopen node-ID (DIP switches / 0x2000), 1..127; the master is 127
#   mode                  0x6060: PPM, CSP, CSV or CST
#   increments_per_rev    encoder quadcounts per motor turn: a 1024-count incremental encoder
#                         (e.g. maxon ENX 16 EASY 1024) gives 4 x 1024 = 4096
#   gear_ratio            motor turns per output turn
#   nominal_current_a, torque_constant_nm_per_a
#                         0x3001:01 and 0x3001:05; the drive derives the rated torque 0x6076 =
#                         I_nom * k_t, the unit of target/actual torque (per-mille) -- the bridge
#                         reads 0x6076 back and refuses to run if it differs
#   current_limit_a       0x3001:02 peak current: caps the output effort at I_max * k_t * gear
#   direction             +1 / -1 between motor and output (mounting)
#   offset                output position at encoder zero (after homing) [rad or m]
#   position_min/max      software limits 0x607D: the URDF limits plus a 0.05 rad margin, as a
#                         backstop behind the bridge's own command limits
#   max_motor_speed_rpm   0x6080 / 0x607F
#   following_error_window  0x6065 [rad or m at the output]
# Gear efficiency is not modelled: effort is the ideal reflected torque.
#
# Shoulder abduction / flexion: 3.0 A * 0.07 N m/A * 120 = 25 N m continuous, 67 N m at the
# 8 A limit (URDF effort 60 N m). Rotation and elbow: 2.0 A, 0.05 N m/A, 100:1 = 10 N m
# continuous, 35 N m peak (URDF 30). 5000 rpm is 4.4 / 5.2 rad/s at the joint (URDF 3.0).
drives:
  - name: shoulder_abduction
    node_id: 1
    mode: CST
    increments_per_rev: 4096
    gear_ratio: 120
    nominal_current_a: 3.0
    torque_constant_nm_per_a: 0.07
    current_limit_a: 8.0
    direction: 1
    offset: 0.0
    position_min: -1.7953
    position_max: 0.3991
    max_motor_speed_rpm: 5000
    following_error_window: 0.1
    quick_stop_deceleration: 20.0
  - name: shoulder_flexion
    node_id: 2
    mode: CST
    increments_per_rev: 4096
    gear_ratio: 120
    nominal_current_a: 3.0
    torque_constant_nm_per_a: 0.07
    current_limit_a: 8.0
    direction: 1
    offset: 0.0
    position_min: -0.3991
    position_max: 2.6680
    max_motor_speed_rpm: 5000
    following_error_window: 0.1
    quick_stop_deceleration: 20.0
  - name: shoulder_rotation
    node_id: 3
    mode: CST
    increments_per_rev: 4096
    gear_ratio: 100
    nominal_current_a: 2.0
    torque_constant_nm_per_a: 0.05
    current_limit_a: 7.0
    direction: 1
    offset: 0.0
    position_min: -0.8354
    position_max: 1.3590
    max_motor_speed_rpm: 5000
    following_error_window: 0.1
    quick_stop_deceleration: 20.0
  - name: elbow_flexion
    node_id: 4
    mode: CST
    increments_per_rev: 4096
    gear_ratio: 100
    nominal_current_a: 2.0
    torque_constant_nm_per_a: 0.05
    current_limit_a: 7.0
    direction: 1
    offset: 0.0
    position_min: -0.0500
    position_max: 2.4062
    max_motor_speed_rpm: 5000
    following_error_window: 0.1
    quick_stop_deceleration: 20.0
