# Defaults of the cable_allocator node (exo_controller/nodes/cable_allocator.py).
cable_allocator:
  ros__parameters:
    robot: cable4            # a cable-driven exo_description robot
    method: min_norm         # min_norm (OSQP QP), min_sum (Eq. 5 LP), safety (Eq. 13 min-max)
    t_min: -1.0              # [N] for every cable; < 0: the geometry's tension_min_n
    t_max: -1.0              # [N] for every cable; < 0: the geometry's tension_max_n
    input_timeout_s: 0.2     # stale command / lost input after this long [s]
    rate_hz: 50.0            # watchdog rate: hold tensions are re-sent this often while input is lost
    diagnostics_rate_hz: 2.0
    realtime_priority: 50    # SCHED_FIFO, as the controller and the bridge: it is in the cable arm's loop
