# joint_controller defaults for rehab4 (paper 001's 4-DoF arm). Pass with --params-file to
# override; the node also reads this file for its defaults when robot:=rehab4.
#
# VSDH (paper 001, Eq. 19) suite gains. The paper's own sets are slow (Sec. 4.3: Eq. 19
# C=(8,10,6,2), K=(25,35,30,20), lambda=50; Eq. 51 C=(1,2.5,0.3,0.5), K=(10,15,15,1): about
# 0.12 m of the 0.63 m start error remains after 5 s on this model). The suite's set below,
# checked by tests/exo_controller/test_vsdh.py on paper 001 Sec. 4.1 (q(0) = (-30, 20, 0, 60)
# deg to x_d = (0.4989, 0.0887, -0.3229) m): end-point error <= 1 mm at 5 s (0.1 mm in the
# continuous-time model, 0.07 mm as a 1 kHz sampled controller), the end point within 1e-6 m
# of the plane O-B-B' throughout (1e-10 m continuous, 1e-7 m at 1 kHz), peak torques <= 0.72
# of the effort limits:
#   damping C [N m s/rad], Cartesian stiffness K [N/m] (3 values; 4 values = joint side, the
#   paper's reading), the spring acting on dx clipped to 0.02 m (at most 16 N of spring force
#   for a far target: with 0.05 m the reach passed the joint velocity limits, 1.2x at the
#   elbow; 0.02 m keeps it at 0.52x), lambda as Arimoto's constraint force (phi decays as a
#   critically damped second-order system with omega = plane_omega = 35 rad/s: the rate that
#   still holds when the command delay the prediction uses is 15 ms short or 20 ms long, in
#   tests/exo_controller/test_loop_margin.py; 60 rad/s kept the plane to 3 mm instead of
#   5.8 mm but flailed at 10 ms short, 8.9x the velocity limit; 30 rad/s holds 20 ms short
#   with the plane at 7.5 mm), and a null-space
#   joint spring (10 N m/rad) toward the middle of the joint ranges that steers the self-motion
#   (the elbow swinging about O-B, which Eq. 19 leaves free: without it Sec. 4.1 ends with
#   q3 = -71 deg, outside [-45, 75]; with it at (-70, 100, -7, 45) deg, near the paper's
#   q(inf) = (-60, 100, -20, 45), inside the ranges throughout).
/**:
  ros__parameters:
    law: vsdh
    rate_hz: 200.0
    command_timeout: 0.25          # [s] stale joint state / late trajectory -> hold
    reference_timeout: 0.0         # [s] 0: a trajectory holds its last point after its end
    htf_steps: 10                  # paper 001: alpha = 5 (N = 10)
    htf_step_threshold: 0.5        # [N m] per-cycle change that counts as a step
    stream_rate_hz: 20.0           # law position: paper 000 streamed at 20 Hz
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
      damping: [5.0, 5.0, 2.5, 1.5]
      stiffness: [800.0, 800.0, 800.0]
      lambda_mode: constraint
      lambda_gain: 50.0
      plane_omega: 35.0            # [rad/s] (0 = 0.3 rate_hz)
      plane_zeta: 1.0
      spring_saturation: 0.02      # [m]: keeps the reach within the joint velocity limits
      posture_gain: [10.0, 10.0, 10.0, 10.0]
    pd_gravity:                    # paper 002 Eq. 11, [N m/rad], [N m s/rad]
      kp: [60.0, 60.0, 30.0, 30.0]
      kd: [6.0, 6.0, 3.0, 3.0]
    computed_torque:               # paper 002 Eq. 11: kp = w^2, kd = 2 w (w = 10 rad/s)
      kp: [100.0, 100.0, 100.0, 100.0]
      kd: [20.0, 20.0, 20.0, 20.0]
      ki: [300.0, 300.0, 300.0, 300.0]   # [1/s^3] integral against unmodelled friction (< kp kd)
      integral_limit: 0.1          # [rad s] anti-windup per joint
    hold:                          # safe law: hold the latched position + gravity
      kp: [40.0, 40.0, 20.0, 20.0]
      kd: [4.0, 4.0, 2.0, 2.0]
    vsd:                           # paper 001 Eqs. 1-5, Sec. 2.2 parameters
      enabled: [false, false, false, false]
      j_m: 0.05
      b_m: 0.3
      k_s: 10.0
      b_s: 1.012
