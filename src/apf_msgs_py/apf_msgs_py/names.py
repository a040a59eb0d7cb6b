"""Topic, frame and joint names of the graph.

Topic names are relative so that a namespace (``/uav1``) puts several vehicles side by side;
``/clock`` is global by ROS convention.
"""

# Topics (docs/design.md §2).
ODOM = 'odom'
GOAL_POSE = 'goal_pose'
OBSTACLES = 'obstacles'
CMD_VEL = 'cmd_vel'
CMD_ROTOR_SPEEDS = 'cmd_rotor_speeds'
CLOCK = '/clock'
# Diagnostics and visualisation on top of the contract.
PLANNER_STATUS = 'planner_status'
PATH = 'path'
PLANNER_MARKERS = 'planner_markers'
SIM_STATUS = 'sim_status'  # the simulator's vehicle state: FLYING, LANDED or CRASHED (latched)
POINTS = 'points'  # sensor_msgs/PointCloud2 of the simulated LiDAR (frame base_link)
PLANNER_MAP = 'planner_map'  # the planner's local map for RViz (MarkerArray, low rate)
MISSION = 'mission'  # nav_msgs/Path: waypoints flown in order (docs/reference/services.md)
ROTORS_ENABLED = 'rotors_enabled'  # std_msgs/Bool, latched: the planner tells the controller
# to idle the rotors (False: 0 rad/s, after an emergency stop or a landing) or to fly (True)
DIAGNOSTICS = '/diagnostics'  # diagnostic_msgs/DiagnosticArray of every node, 1 Hz (absolute)

# Services (std_srvs/srv/Trigger, relative like the topics; docs/reference/services.md).
TAKEOFF = 'takeoff'
LAND = 'land'
HOLD = 'hold'
RESUME = 'resume'
CANCEL = 'cancel'
EMERGENCY_STOP = 'emergency_stop'
COMMANDS = (TAKEOFF, LAND, HOLD, RESUME, CANCEL, EMERGENCY_STOP)
"""Every vehicle command, served by the vehicle's planner."""
ALL_NAMESPACE = '/all'
"""``/all/<command>``: the command for every vehicle of a multi-vehicle graph."""
SERVICE_NAMES = (*COMMANDS, ALL_NAMESPACE)
"""The names above that are services (or their namespace), not topics."""

# Frames (REP-103): world ENU and body FLU.
WORLD_FRAME = 'odom'
BODY_FRAME = 'base_link'
ACCEPTED_WORLD_FRAMES = frozenset({WORLD_FRAME})
ACCEPTED_CLOUD_FRAMES = frozenset({WORLD_FRAME, BODY_FRAME})
"""Frames a point cloud may come in: ``odom`` (registered) or ``base_link`` (the sensor's,
placed in ``odom`` with the odometry at the cloud's stamp)."""

# Rotor joints in the JointState of cmd_rotor_speeds, '+' layout in FLU: 1 front, 2 left,
# 3 rear, 4 right.
ROTOR_NAMES = ('rotor_1', 'rotor_2', 'rotor_3', 'rotor_4')

# Node names.
SIM_NODE = 'quad_sim'
PLANNER_NODE = 'apf_planner'
CONTROLLER_NODE = 'quad_controller'
RECORDER_NODE = 'graph_recorder'
VIEW_NODE = 'foxglove_view'  # the live view (apf_view): serves the graph to Foxglove
FLEET_NODE = 'fleet_commander'  # /all/<command> of a multi-vehicle graph


def vehicle_namespace(index: int) -> str:
    """The namespace of vehicle ``index`` (0-based) of a multi-vehicle graph: ``/uav1``..."""
    return f'/uav{index + 1}'


def vehicle_prefix(index: int) -> str:
    """The simulator's topic prefix of vehicle ``index`` (0-based): ``uav1/``, ... (relative,
    so that ``uav1/odom`` is ``/uav1/odom`` from the root namespace)."""
    return f'uav{index + 1}/'
