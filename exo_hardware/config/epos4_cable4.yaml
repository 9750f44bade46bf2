# EPOS4 drive table for the cable4 robot (paper 002: six cable motors on the shoulder cuff, tension control (CST)).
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
# Cables: position = length [m], velocity [m/s], effort = tension [N]. Spool radius 15 mm on a
# 26:1 planetary gear; positive motor torque along `direction` winds the cable in (tension > 0,
# length decreasing). 2.0 A * 0.03 N m/A * 26 / 0.015 m = 104 N continuous, 312 N at the 6 A
# limit (T_max 150 N for cables 1-4, 100 N for 5-6 in exo_description's cable4_geometry.yaml).
# `offset` is the cable length at encoder zero: set it after homing (0 here, so lengths are
# relative). 8000 rpm is 0.48 m/s of cable.
drives:
  - name: cable_1
    node_id: 1
    mode: CST
    increments_per_rev: 4096
    gear_ratio: 26
    nominal_current_a: 2.0
    torque_constant_nm_per_a: 0.03
    current_limit_a: 6.0
    direction: 1
    offset: 0.0
    max_motor_speed_rpm: 8000
    spool_radius_m: 0.015
    following_error_window: 0.01
    quick_stop_deceleration: 2.0
    profile_velocity: 0.2
    profile_acceleration: 1.0
  - name: cable_2
    node_id: 2
    mode: CST
    increments_per_rev: 4096
    gear_ratio: 26
    nominal_current_a: 2.0
    torque_constant_nm_per_a: 0.03
    current_limit_a: 6.0
    direction: 1
    offset: 0.0
    max_motor_speed_rpm: 8000
    spool_radius_m: 0.015
    following_error_window: 0.01
    quick_stop_deceleration: 2.0
    profile_velocity: 0.2
    profile_acceleration: 1.0
  - name: cable_3
    node_id: 3
    mode: CST
    increments_per_rev: 4096
    gear_ratio: 26
    nominal_current_a: 2.0
    torque_constant_nm_per_a: 0.03
    current_limit_a: 6.0
    direction: 1
    offset: 0.0
    max_motor_speed_rpm: 8000
    spool_radius_m: 0.015
    following_error_window: 0.01
    quick_stop_deceleration: 2.0
    profile_velocity: 0.2
    profile_acceleration: 1.0
  - name: cable_4
    node_id: 4
    mode: CST
    increments_per_rev: 4096
    gear_ratio: 26
    nominal_current_a: 2.0
    torque_constant_nm_per_a: 0.03
    current_limit_a: 6.0
    direction: 1
    offset: 0.0
    max_motor_speed_rpm: 8000
    spool_radius_m: 0.015
    following_error_window: 0.01
    quick_stop_deceleration: 2.0
    profile_velocity: 0.2
    profile_acceleration: 1.0
  - name: cable_5
    node_id: 5
    mode: CST
    increments_per_rev: 4096
    gear_ratio: 26
    nominal_current_a: 2.0
    torque_constant_nm_per_a: 0.03
    current_limit_a: 6.0
    direction: 1
    offset: 0.0
    max_motor_speed_rpm: 8000
    spool_radius_m: 0.015
    following_error_window: 0.01
    quick_stop_deceleration: 2.0
    profile_velocity: 0.2
    profile_acceleration: 1.0
  - name: cable_6
    node_id: 6
    mode: CST
    increments_per_rev: 4096
    gear_ratio: 26
    nominal_current_a: 2.0
    torque_constant_nm_per_a: 0.03
    current_limit_a: 6.0
    direction: 1
    offset: 0.0
    max_motor_speed_rpm: 8000
    spool_radius_m: 0.015
    following_error_window: 0.01
    quick_stop_deceleration: 2.0
    profile_velocity: 0.2
    profile_acceleration: 1.0
