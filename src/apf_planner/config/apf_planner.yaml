# Default parameters of the APF planner (docs/design.md §4: one gain set per method with which
# the paper's qualitative claims hold on its scenes). Pass with --params-file.
apf_planner:
  ros__parameters:
    method: new                        # khatib | virtual | virtual_printed | new | robust
    plan_rate_hz: 50.0
    odom_timeout_s: 0.5                # wall s without odometry: STALE (said once)
    apf:
      attractive_gain_1_s: 1.0         # k_a
      influence_radius_m: 4.0          # r_O, within [2.83, 4.53] for the paper's scenes
      max_speed_m_s: 2.0               # v_max
      khatib_repulsive_gain_m4_s: 15.0 # k_r of khatib / virtual / virtual_printed
      virtual_gain_m3_s: 1.0           # k_v
      new_repulsive_gain_m2_s: 0.25    # k_r of new / robust
      min_distance_m: 0.01             # lower clamp of the obstacle distance
      # robust only (apf_planner.core.robust): safety filter and escape planner
      robust_safety_radius_m: 0.68     # clearance kept: vehicle radius 0.48 + 0.2 margin
      robust_brake_accel_m_s2: 2.0     # braking deceleration the speed limit assumes
      robust_response_s: 0.8           # velocity lag behind the setpoint
      robust_stuck_window_s: 2.0       # no progress for this long = stuck
      robust_stuck_progress_m: 0.1     # progress that resets the window
      robust_stall_speed_m_s: 0.02     # a field this weak away from the goal = stuck at once
      robust_lookahead_m: 1.5          # sub-goal distance along the escape path
      robust_grid_m: 0.25              # escape grid cell size
      robust_grid_margin_m: 5.0        # escape grid margin around vehicle and goal
      robust_min_altitude_m: 0.3       # lowest z of the escape grid
    progress:
      goal_tolerance_m: 0.1
      speed_tolerance_m_s: 0.1
      hold_s: 1.0
      stuck_window_s: 5.0
      stuck_progress_m: 0.05
    viz:                               # path and planner_markers for RViz (frame odom)
      enabled: true
      rate_hz: 10.0                    # planner_markers, Hz of odometry time (<= plan_rate_hz)
      path_rate_hz: 2.0                # path, Hz of odometry time
      path_min_step_m: 0.1             # decimation of the path by distance
      path_max_poses: 500              # bound on the path's length
    workspace:                         # goals outside this box are refused with the reason
      half_width_m: 500.0              # |x|, |y| <= this around the odom origin (1 km across)
      max_altitude_m: 120.0            # highest goal z
      ground_z_m: 0.0                  # ground plane (the scenario's ground_z_m; launch.py sets it)
