"""QoS profiles of the graph (docs/design.md §2, the QoS rule).

DDS matches a publisher and a subscription only if the subscription asks for no more than the
publisher offers. ``ros2 topic pub`` and RViz publish reliable + volatile, so a subscription that
demanded transient local would never hear them. Inputs a user may publish by hand (goal,
obstacles) are therefore subscribed twice: once volatile (matches everyone) and once transient
local (matches latching publishers and receives their last sample after a restart).
"""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

# High-rate state and commands: reliable, keep only what is fresh.
STATE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
COMMAND = STATE

# What late joiners need (the simulator's obstacles, the project's goal sender): latched.
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

# Subscriptions to user inputs: one of each durability, feeding one callback.
USER_INPUT_VOLATILE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
USER_INPUT_LATCHED = LATCHED

# Status and visualisation: reliable, shallow.
STATUS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
