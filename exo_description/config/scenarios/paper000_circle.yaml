# Paper 000: industrial6 tracks a 0.10 m circle planned by zeroing dynamics (ZD), in the sim,
# joints driven by computed torque. The demo and exo_description/launch/paper000_circle.launch.py
# both start the nodes with this file; the plane (circle.plane: xy | xz) and the potential-energy
# row (pe_constraint: true | false) are the scenario's two switches.
# Start: paper 000's theta0 = [1.2pi/8, 1.2pi/6, 0, 1.2pi/3, -1.2pi/6, 1.2pi/4] rad.
hardware_bridge:
  ros__parameters:
    robot: industrial6
    mode: sim
    rate_hz: 200.0
    command_timeout: 0.5           # [s] generous: the demo shares two cores with everything
    initial_positions: [0.471238898, 0.628318531, 0.0, 1.256637061, -0.628318531, 0.942477796]
    sim:
      damping: 0.0
      coulomb: 0.0
joint_controller:
  ros__parameters:
    robot: industrial6
    command_timeout: 0.5
    law: computed_torque
    rate_hz: 200.0
    friction:                     # the sim arm's, for the delay compensation
      viscous: 0.0
      coulomb: 0.0
planner:
  ros__parameters:
    robot: industrial6
    method: zd
    gamma: 100.0
    activation: linear
    pe_constraint: true
    rate_hz: 100.0
    substeps: 10                  # RK4 at 1 kHz
    circle:
      radius_m: 0.10
      plane: xz
      period_s: 10.0
      duration_s: 10.0
