# EPOS4 drive table for the industrial6 robot (paper 000: six revolute joints, position set-points streamed in PPM as the paper did at 20 Hz).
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
#   profile_velocity, profile_acceleration
#                         PPM 0x6081 / 0x6083 (= 0x6084) at the output: the drive's own profile
#                         between streamed set-points. With change-set-immediately at 20 Hz
#                         (paper 000) it must catch up with a 50 ms step in well under 50 ms:
#                         20 rad/s^2 is 30600 rpm/s at a 160:1 motor (19100 at 100:1), 1.5 rad/s
#                         is far above the circle's joint speeds (< 0.5 rad/s)
# Gear efficiency is not modelled: effort is the ideal reflected torque.
#
# Joints 1-3: 3.0 A * 0.05 N m/A * 160 (harmonic drive) = 24 N m continuous, 72 N m at the
# 9 A limit (URDF effort 40 N m). Joints 4-5: 2.0 A, 0.05 N m/A, 100:1 = 10 N m continuous,
# 30 N m peak (URDF 20). Joint 6: 1.0 A, 0.03 N m/A, 100:1 = 3 N m, 9 N m peak (URDF 5).
# 6000 rpm at the motor is 3.9 rad/s (160:1) and 6.3 rad/s (100:1) at the joint (URDF 2.5).
drives:
  - name: joint_1
    node_id: 1
    mode: PPM
    increments_per_rev: 4096
    gear_ratio: 160
    nominal_current_a: 3.0
    torque_constant_nm_per_a: 0.05
    current_limit_a: 9.0
    direction: 1
    offset: 0.0
    position_min: -3.0171
    position_max: 3.0171
    max_motor_speed_rpm: 6000
    following_error_window: 0.05
    profile_velocity: 1.5
    profile_acceleration: 20.0
    quick_stop_deceleration: 20.0
  - name: joint_2
    node_id: 2
    mode: PPM
    increments_per_rev: 4096
    gear_ratio: 160
    nominal_current_a: 3.0
    torque_constant_nm_per_a: 0.05
    current_limit_a: 9.0
    direction: 1
    offset: 0.0
    position_min: -3.0171
    position_max: 3.0171
    max_motor_speed_rpm: 6000
    following_error_window: 0.05
    profile_velocity: 1.5
    profile_acceleration: 20.0
    quick_stop_deceleration: 20.0
  - name: joint_3
    node_id: 3
    mode: PPM
    increments_per_rev: 4096
    gear_ratio: 160
    nominal_current_a: 3.0
    torque_constant_nm_per_a: 0.05
    current_limit_a: 9.0
    direction: 1
    offset: 0.0
    position_min: -3.0171
    position_max: 3.0171
    max_motor_speed_rpm: 6000
    following_error_window: 0.05
    profile_velocity: 1.5
    profile_acceleration: 20.0
    quick_stop_deceleration: 20.0
  - name: joint_4
    node_id: 4
    mode: PPM
    increments_per_rev: 4096
    gear_ratio: 100
    nominal_current_a: 2.0
    torque_constant_nm_per_a: 0.05
    current_limit_a: 6.0
    direction: 1
    offset: 0.0
    position_min: -3.0171
    position_max: 3.0171
    max_motor_speed_rpm: 6000
    following_error_window: 0.05
    profile_velocity: 1.5
    profile_acceleration: 20.0
    quick_stop_deceleration: 20.0
  - name: joint_5
    node_id: 5
    mode: PPM
    increments_per_rev: 4096
    gear_ratio: 100
    nominal_current_a: 2.0
    torque_constant_nm_per_a: 0.05
    current_limit_a: 6.0
    direction: 1
    offset: 0.0
    position_min: -3.0171
    position_max: 3.0171
    max_motor_speed_rpm: 6000
    following_error_window: 0.05
    profile_velocity: 1.5
    profile_acceleration: 20.0
    quick_stop_deceleration: 20.0
  - name: joint_6
    node_id: 6
    mode: PPM
    increments_per_rev: 4096
    gear_ratio: 100
    nominal_current_a: 1.0
    torque_constant_nm_per_a: 0.03
    current_limit_a: 3.0
    direction: 1
    offset: 0.0
    position_min: -3.0171
    position_max: 3.0171
    max_motor_speed_rpm: 6000
    following_error_window: 0.05
    profile_velocity: 1.5
    profile_acceleration: 20.0
    quick_stop_deceleration: 20.0
