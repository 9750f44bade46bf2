# Paper 000's experiment: the ZD circle streamed as joint positions to six EPOS4 drives over
# CANopen. Here the drives are the in-process EPOS4 emulator on python-can's virtual bus
# (emulate: true); on a real bus set can.interface: socketcan, can.channel: can0, emulate: false.
# Drive modes: the drive table's (PPM, streamed at 20 Hz as in the paper) unless can.mode says
# otherwise (CSP: cyclic synchronous position on every SYNC).
hardware_bridge:
  ros__parameters:
    robot: industrial6
    mode: can
    rate_hz: 100.0
    command_timeout: 0.5
    emulate: true
    can:
      interface: virtual
      channel: exo_demo_can
      bitrate: 1000000
      heartbeat_ms: 100
      mode: ''                    # '' = drive table (PPM); CSP for cyclic synchronous position
    initial_positions: [0.471238898, 0.628318531, 0.0, 1.256637061, -0.628318531, 0.942477796]
joint_controller:
  ros__parameters:
    robot: industrial6
    command_timeout: 0.5
    law: position
    rate_hz: 100.0
    stream_rate_hz: 20.0          # paper 000: joint angles renewed at 20 Hz
planner:
  ros__parameters:
    robot: industrial6
    method: zd
    gamma: 100.0
    pe_constraint: true
    rate_hz: 100.0
    substeps: 10
    circle:
      radius_m: 0.10
      plane: xz
      period_s: 10.0
      duration_s: 10.0
