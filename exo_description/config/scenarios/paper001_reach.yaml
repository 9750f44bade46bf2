# Paper 001, Sec. 4.1: rehab4 reaches from x_0 = (0.4473, -0.2968, 0.1713) m, q(0) = (-30, 20,
# 0, 60) deg, to x_d = (0.4989, 0.0887, -0.3229) m. Three controllers: SNDF plan + computed
# torque (Eq. 50; goal_joint q(inf) = (-60, 100, -20, 45) deg), VSDH without the plane
# constraint (Eq. 51: vsdh.lambda_mode none) and with it (Eq. 19: vsdh.lambda_mode constraint),
# both given goal_point x_d. Gains: the suite defaults of exo_controller/config/joint_controller_rehab4.yaml.
hardware_bridge:
  ros__parameters:
    robot: rehab4
    mode: sim
    rate_hz: 200.0
    command_timeout: 0.5           # [s] generous: the demo shares two cores with everything
    initial_positions: [-0.523598776, 0.349065850, 0.0, 1.047197551]
joint_controller:
  ros__parameters:
    robot: rehab4
    command_timeout: 0.5
    law: vsdh
    rate_hz: 200.0
    vsdh:
      lambda_mode: constraint
planner:
  ros__parameters:
    robot: rehab4
    method: sndf
    duration_s: 3.0
    rate_hz: 100.0
