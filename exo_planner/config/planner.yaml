# Defaults of the exo_planner `planner` node (ros2 run exo_planner planner --ros-args --params-file ...)
/**:
  ros__parameters:
    robot: industrial6            # exo_description robot name or URDF path
    method: zd                    # zd | sndf | poly_nullspace (how point goals are planned; paths always use ZD)
    frame_id: base_link           # frame of planned_path and of accepted goal_path / goal_point
    # zeroing dynamics (paper 000)
    gamma: 100.0                  # [1/s]
    activation: linear            # linear | power_sigmoid | sinh
    activation_p: 3.0
    activation_xi: 4.0
    pe_constraint: true           # add the potential-energy row (off = paper's baseline)
    rate_hz: 100.0                # output sample rate of joint_trajectory [Hz]
    substeps: 10                  # RK4 steps per output sample (10 -> 1 kHz integration)
    limit_gain: 20.0              # [1/s] joint may approach a limit no faster than this times its distance
    limit_margin_rad: 0.0         # keep this far inside the URDF limits [rad]
    velocity_scale: 1.0           # fraction of the URDF velocity limits ZD may use
    # point-to-point (SNDF of paper 001, polynomial of paper 002)
    duration_s: 0.0               # 0 = shortest duration within p2p_velocity_scale * velocity limits
    min_duration_s: 1.0
    p2p_velocity_scale: 0.5
    zero_end_velocity: false      # SNDF: subtract the density's end value so the speed starts/ends at 0
    poly.samples: 200
    poly.k_min: -400.0
    poly.k_max: 400.0
    poly.max_evaluations: 300
    poly.margin_target: 10.0      # [N] tension margin worth bending the polynomial for (< 0: maximise)
    feasibility.t_min: -1.0       # [N] cable tension bounds of the feasibility test; < 0 = robot's own
    feasibility.t_max: -1.0
    # goals
    max_start_offset_m: 0.01      # reject paths that start farther than this from the end point
    start_delay_s: 0.5            # [s] a plan is due this long after it is published (header stamp)
    dds_realtime_priority: 20     # SCHED_FIFO of the DDS threads only (0 = off; the loops run at 50)
    joint_state_timeout_s: 2.0    # a start older than this is stale (0 = never stale)
    # circle planned by the ~/plan_circle service (std_srvs/Trigger)
    circle.radius_m: 0.10
    circle.plane: xy              # xy | xz | yz
    circle.period_s: 10.0
    circle.duration_s: 10.0
    circle.phase_rad: 0.0
    circle.centre: [0.0]          # [x, y, z] m; any other length = the circle through the current end point
