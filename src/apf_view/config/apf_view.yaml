# Default parameters of the live view (apf_view.core.params.ViewParams). Pass with --params-file.
foxglove_view:
  ros__parameters:
    host: 127.0.0.1                    # loopback: this machine only (0.0.0.0: every interface)
    port: 8765                         # WebSocket port (0: a free one, said in the log)
    vehicles: 0                        # 0: one vehicle in the root namespace; N: /uav1../uavN
    mcap_path: ''                      # MCAP file of the same channels ('': none)
    backlog_messages: 64               # per client; the oldest is dropped when full
    scene_rate_hz: 10.0                # vehicle scenes per simulated second
    transform_rate_hz: 50.0            # transforms, time series, server time per simulated s
    world_period_s: 1.0                # simulated s between repeats of an unchanged world
    ceiling_m: 10.0                    # unbounded obstacles drawn up to this above the ground
    vehicle_radius_m: 0.48             # sphere around each vehicle, m
    arm_length_m: 0.315                # arm length of the drawn body, m
    max_cloud_points: 500000           # larger scans are not served
