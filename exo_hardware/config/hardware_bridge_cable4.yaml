# hardware_bridge parameters for cable4 (paper 002, 4 joints driven by 6 cables (commands on cable_command: tension [N])).
# The node loads this file as its defaults when robot is cable4; parameters on the command line or
# in another params file win. Also usable directly:
#   ros2 run exo_hardware hardware_bridge --ros-args --params-file hardware_bridge_cable4.yaml
# Units: SI (s, Hz, rad, N m); can.bitrate in bit/s, can.heartbeat_ms in ms.
hardware_bridge:
  ros__parameters:
    robot: cable4
    mode: sim                     # sim | can
    rate_hz: 100.0                 # bridge cycle: supervision, SYNC (can), joint_states
    command_timeout: 0.25         # [s] no valid command -> hold (quick stop in torque mode)
    diagnostics_period: 1.0       # [s]
    command_deadline: 0.0         # [s] effort/tension command lifetime from its stamp; 0 = max(5 periods, 0.05 s)
    hold_coast_s: 0.1             # [s] after a deadline the arm coasts this long (no acceleration), then is held
    position_lead_s: 0.1          # [s] CSP drives: the last position command advanced along its velocity, at most this far; 0 = off
    realtime_priority: 50         # SCHED_FIFO of every thread + mlockall; 0 = off (docs/bridge_safety.md)
    supervisor:                   # the bridge's own limits (docs/bridge_safety.md)
      position_margin_rad: 0.02   # inside the URDF limits; motion into the band trips
      velocity_factor: 1.0        # |v| limit = URDF velocity limit x this
      end_point_speed_max_m_s: 0.0  # 0 = off
      reduced_speed: false        # true: end point capped at 0.25 m/s (ISO 10218-1 T1)
      runaway_cycles: 5           # cycles at >= 95 % effort with growing |v|
      forecast_cycles: 2          # velocity forecast horizon under an effort command; 0 = off
      stop_timeout_s: 1.0         # quick stop -> disable at rest, at the latest after this
    can:
      interface: virtual          # socketcan on a real bus
      channel: exo_can0           # can0 on a real bus
      bitrate: 1000000
      heartbeat_ms: 100
    emulate: false                # true only with interface virtual: EPOS4 emulators in-process
    drive_table: ''               # '' = config/epos4_cable4.yaml of exo_hardware
    initial_positions: [0.0, 0.0, 0.0, 0.1]   # [rad] URDF order: start of the sim or emulated arm; real drives: ignored
    sim:
      physics_hz: 2000.0          # integration rate, >= 1000
      damping: 0.5                # [N m s/rad] viscous, every joint
      coulomb: 0.1                # [N m] Coulomb friction, every joint
      servo_hz: 20.0              # bandwidth of the drive-like position/velocity loops
      profile_acceleration: 10.0  # [rad/s^2] servo reference acceleration, quick-stop deceleration
