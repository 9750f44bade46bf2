# Paper 002: cable4 moves from x_i = [-0.4731, -0.1698, 0.2536] m to x_f = [-0.4321, -0.2044,
# 0.3156] m along the 4th-order polynomial whose nullspace parameter keeps the cable tensions
# feasible, tracked by computed torque; the cable_allocator turns joint torques into the six
# tensions (method min_norm or safety, paper 002 Eq. 13), and the sim arm is pulled by them.
# Start: exo_description's wrist-point IK of x_i (paper 002, Fig. 4), rad.
hardware_bridge:
  ros__parameters:
    robot: cable4
    mode: sim
    rate_hz: 200.0
    command_timeout: 0.5           # [s] generous: the demo shares two cores with everything
    initial_positions: [1.05812, 0.632265, 0.809743, 0.488101]
    sim:                          # no gearbox in the joints; the damping is the arm's tissue
      damping: 0.3                # [N m s/rad]
      coulomb: 0.05               # [N m]
joint_controller:
  ros__parameters:
    robot: cable4
    command_timeout: 0.5
    law: computed_torque
    rate_hz: 200.0
    friction:                     # the sim arm's, for the delay compensation
      viscous: 0.3
      coulomb: 0.05
    computed_torque:              # stiffer than the robot default (100/20/300) for tracking,
      kp: [200.0, 200.0, 200.0, 200.0]    # yet a steady 40 ms loop delay swings kp 400 to a
      kd: [28.0, 28.0, 28.0, 28.0]        # 0.11 rad joint error (kp 200: 0.03 rad; offline
      ki: [400.0, 400.0, 400.0, 400.0]    # loop of these nodes' code, README limitations)
cable_allocator:
  ros__parameters:
    robot: cable4
    method: min_norm
    input_timeout_s: 0.5
planner:
  ros__parameters:
    robot: cable4
    method: poly_nullspace
    duration_s: 2.0
    rate_hz: 100.0
