# joint_controller defaults for industrial6 (paper 000). Paper 000 streamed positions to
# EPOS4 drives in profile-position mode at 20 Hz (law position, stream_rate_hz 20); in the sim
# the suite drives it by computed torque. The wrist links are light (smallest mass-matrix
# eigenvalue ~1e-3 kg m^2), so the joint-space PD and hold gains of the wrist are small;
# computed torque weights its gains by the mass matrix and needs no such care.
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
    vsdh:                          # VSDH is defined for 4-DoF arms; the values keep the shapes valid
      damping: [3.0, 3.0, 2.0, 0.5, 0.5, 0.1]
      stiffness: [400.0, 400.0, 400.0]
      lambda_mode: constraint
      lambda_gain: 50.0
      plane_omega: 0.0
      plane_zeta: 1.0
      spring_saturation: 0.05
      posture_gain: [2.0, 2.0, 2.0, 0.5, 0.5, 0.1]
    pd_gravity:
      kp: [40.0, 40.0, 20.0, 2.0, 2.0, 0.5]
      kd: [4.0, 4.0, 2.0, 0.2, 0.2, 0.05]
    computed_torque:
      kp: [100.0, 100.0, 100.0, 100.0, 100.0, 100.0]
      kd: [20.0, 20.0, 20.0, 20.0, 20.0, 20.0]
      ki: [300.0, 300.0, 300.0, 300.0, 300.0, 300.0]   # [1/s^3] integral against unmodelled friction (< kp kd)
      integral_limit: 0.1          # [rad s] anti-windup per joint
    hold:
      kp: [30.0, 30.0, 20.0, 2.0, 2.0, 0.5]
      kd: [3.0, 3.0, 2.0, 0.2, 0.2, 0.05]
    vsd:
      enabled: [false, false, false, false, false, false]
      j_m: 0.05
      b_m: 0.3
      k_s: 10.0
      b_s: 1.012
