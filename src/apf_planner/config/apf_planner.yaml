# Default parameters of the APF planner (docs/design.md §4: one gain set per method with which
# the paper's qualitative claims hold on its scenes). Pass with --params-file.
apf_planner:
  ros__parameters:
    autostart: true                    # configure and activate at start (false: the launcher does)
    method: new                        # khatib | virtual | virtual_printed | new | robust
    plan_rate_hz: 50.0
    neighbours: ''                     # other vehicles' odometry topics, comma-separated
    neighbour_radius_m: 0.48           # their radius (the vehicle radius)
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
      robust_right_hand_m_s: 1.5       # several vehicles: sideways speed of the right-hand rule
      robust_right_hand_range_m: 4.0   # room beyond the safety radius where the rule acts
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
    obstacles:                         # what the planner avoids: markers | points | both
      source: markers                  # obstacles avoided: markers (the obstacles MarkerArray), ...
      max_cloud_age_s: 0.5             # a cloud older than this against the newest odometry is ...
      max_cloud_points: 500000         # a cloud of more points is refused
      map_rate_hz: 1.0                 # planner_map publish rate, Hz of odometry time
    map:                               # local map of the clouds (obstacles.source points/both)
      voxel_m: 0.2                     # cell size of the local map, m
      capacity: 40000                  # most cells the map holds (its memory bound)
      radius_m: 25.0                   # cells and returns farther than this from the sensor are ...
      decay_s: 60.0                    # a cell without a return for this long is dropped, s
      hit_max: 3                       # evidence cap: see-throughs that free a well-seen cell
      ground_band_m: 0.15              # returns this close above the ground are the ground, not ...
      clear_margin_m: 0.3              # a beam clears a cell only if its return lies this much ...
      clear_no_return: true            # a beam of the sensor layout with no return clears up to ...
      blind_speed_m_s: 0.3             # vertical speed allowed beyond the sensor fan's slope, m/s
      track_velocity: true             # estimate each cluster's velocity from successive scans ...
      track_max_speed_m_s: 3.0         # a cluster's velocity is capped at this speed, and a ...
      track_min_speed_m_s: 0.15        # a cluster slower than this holds still (velocity ...
      track_gain: 0.3                  # weight of a new measurement in a cluster's filtered ...
      track_min_scans: 3               # scans with a measurement before a cluster's velocity is ...
      track_min_points: 20             # returns matched to the previous scan that make a ...
      track_stride: 2                  # the tracker matches every this many columns' returns
    lidar:                             # the beam layout the map clears along (the simulator's)
      rate_hz: 10.0                    # scan rate, Hz of simulated time (OS0: 10 or 20)
      channels: 32                     # number of channels (beams stacked vertically)
      vertical_min_deg: -45.0          # elevation of the lowest channel, deg
      vertical_max_deg: 45.0           # elevation of the highest channel, deg
      columns: 1024                    # azimuth steps per scan (1024: 0.35 deg)
      horizontal_min_deg: -180.0       # azimuth of the first column, deg
      horizontal_fov_deg: 360.0        # horizontal field of view, deg
      min_range_m: 0.5                 # returns nearer than this are dropped, m
      max_range_m: 50.0                # no return beyond this range, m
      range_noise_m: 0.03              # range noise, one standard deviation, m
      point_obstacle_radius_m: 0.1     # radius the sensor gives the paper's radius-0 point ...
      seed: 0                          # seed of the range noise
    takeoff:                           # the takeoff service (docs/reference/services.md)
      height_m: 1.0                    # climbs to this height above the ground, m
    land:                              # the land service
      speed_m_s: 0.5                   # descends at most this fast (crash speed 1 m/s), m/s
