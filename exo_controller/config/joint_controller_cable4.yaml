# joint_controller defaults for cable4 (paper 002's cable-driven arm). joint_command efforts go
# to the cable_allocator. PD+gravity and computed torque (paper 002, Eq. 11) track the
# polynomial plan; tests/exo_controller/test_computed_torque.py checks them on paper 002's
# x_i' -> x_f motion (settling to 1 mm: PD about 2.2 s, computed torque about 0.4 s).
/**:
  ros__parameters:
    law: computed_torque
    rate_hz: 200.0
    command_timeout: 0.25
    reference_timeout: 0.0
    htf_steps: 10
    htf_step_threshold: 0.5
    stream_rate_hz: 20.0
    # Delay compensation (exo_controller/prediction.py): each joint state is predicted to the
    # instant the command will act, with the model, the commanded torques and the arm's joint
    # friction below (identify it on your device; these are the sim's values). The gains are
    # sized for delay_budget of unpredicted delay (tests/exo_controller/test_loop_margin.py).
    delay_compensation: true
    delay_budget: 0.04             # [s]
    command_delay: -1.0            # [s] < 0: as the bridge measures it
    friction:
      viscous: 0.5                 # [N m s/rad] per joint (scalar = every joint)
      coulomb: 0.1                 # [N m]
    vsdh:
      damping: [3.0, 3.0, 1.5, 1.0]
      stiffness: [400.0, 400.0, 400.0]
      lambda_mode: constraint
      lambda_gain: 50.0
      plane_omega: 0.0
      plane_zeta: 1.0
      spring_saturation: 0.05
      posture_gain: [5.0, 5.0, 5.0, 5.0]
    # Raw-torque gains (PD+gravity, hold) respect each joint's effective inertia 1/(M^-1)_ii,
    # about [0.12, 0.18, 0.008, 0.025] kg m^2 at the paper's start: the light shoulder rotation
    # and elbow take ~10x smaller gains, or the ~15 ms loop through DDS, the allocator and the
    # bridge makes them ring (an offline loop with 15 ms delay: hold error 0.17 rad -> 0.02 rad).
    pd_gravity:
      kp: [50.0, 50.0, 5.0, 10.0]
      kd: [4.0, 4.0, 0.4, 0.8]
    computed_torque:
      kp: [100.0, 100.0, 100.0, 100.0]
      kd: [20.0, 20.0, 20.0, 20.0]
      ki: [300.0, 300.0, 300.0, 300.0]   # [1/s^3] integral against unmodelled friction (< kp kd)
      integral_limit: 0.1          # [rad s] anti-windup per joint
    hold:
      kp: [30.0, 30.0, 5.0, 5.0]
      kd: [3.0, 3.0, 0.5, 0.5]
    vsd:
      enabled: [false, false, false, false]
      j_m: 0.05
      b_m: 0.3
      k_s: 10.0
      b_s: 1.012
