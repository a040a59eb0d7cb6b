# Default parameters of the graph recorder (apf_msgs_py.recorder). Pass with --params-file; the
# launcher adds bag_path (from --record DIR) and use_sim_time.
graph_recorder:
  ros__parameters:
    bag_path: ''                       # rosbag2 folder to create; required
    queue_depth: 100                   # per subscription, keep-last: never blocks a publisher
    discovery_period_s: 0.5            # wall s between looks for other topics; 0: graph only

# The fleet commander (apf_msgs_py.fleet): /all/<command> for a multi-vehicle graph; the
# launcher sets vehicles.
fleet_commander:
  ros__parameters:
    vehicles: 2                        # /uav1 ... /uavN
