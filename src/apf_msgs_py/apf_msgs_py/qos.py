"""QoS profiles of the graph (docs/design.md §2, the QoS rule).

DDS matches a publisher and a subscription only if the subscription asks for no more than the
publisher offers. ``ros2 topic pub`` and RViz publish reliable + volatile, so a subscription that
demanded transient local would never hear them. Inputs a user may publish by hand (goal,
obstacles) are therefore subscribed twice: once volatile (matches everyone) and once transient
local (matches latching publishers and receives their last sample after a restart).
:func:`subscribe_user_input` makes that pair; every node that reads or judges such an input (the
planner, the launcher's flight monitor, the test probe) subscribes through it, so none of them
can hear fewer publishers than the planner does.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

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

# What a monitor judges sample by sample (the launcher's flight monitor, the test probe): the
# same offer, a deeper queue. A Python callback that falls behind the lockstep for a moment
# (fast mode sends odometry at several times 250 Hz) would lose the oldest of STATE's 10
# samples, and with them perhaps the closest approach: 200 is 0.8 s of odometry at 250 Hz.
MONITOR = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=200,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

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
USER_INPUT = (USER_INPUT_VOLATILE, USER_INPUT_LATCHED)
"""The two subscriptions of a user input, volatile first (see :func:`subscribe_user_input`)."""

_Sub = TypeVar('_Sub')


def subscribe_user_input(subscribe: Callable[..., _Sub], msg_type: Any, topic: str,
                         callback: Callable[[Any], None], **kwargs: Any) -> list[_Sub]:
    """Subscribe ``callback`` to the user input ``topic`` once per durability (:data:`USER_INPUT`).

    ``subscribe`` is ``Node.create_subscription`` or ``HotPath.subscribe`` (anything called as
    ``subscribe(msg_type, topic, callback, qos_profile, **kwargs)``). Both subscriptions feed the
    one ``callback``, which hears a latching publisher's sample twice and must ignore the repeat
    (the planner and the flight monitor key goals by stamp, frame and position; the obstacle
    registry treats a repeated marker as no change). Returns the subscriptions, volatile first.
    """
    return [subscribe(msg_type, topic, callback, profile, **kwargs) for profile in USER_INPUT]

# Status and visualisation: reliable, shallow.
STATUS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# Sensor clouds: published reliable (a recorder keeps every scan), subscribed best effort, which
# matches reliable and best-effort publishers alike (most LiDAR drivers publish best effort).
CLOUD_OUT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=2,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
CLOUD_IN = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=2,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
