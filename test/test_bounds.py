"""The bounds on every input (README, topic table) and the rate-limited refusal log: each
refusal names the field, the value and the bound; within the bound a value is taken."""

from __future__ import annotations

import math

from geometry_msgs.msg import Point, TwistStamped
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from visualization_msgs.msg import Marker, MarkerArray

from apf_experiments.graph.hostile import catalogue
from apf_msgs_py import conversions as conv
from apf_msgs_py import names, obstacle_markers, serialized
from apf_msgs_py.core.parameters import ParameterValueError
from apf_msgs_py.core.vehicle import QuadrotorParams
from apf_msgs_py.throttled_log import MAX_KEYS, ThrottledLog, reason_key
from apf_planner.core.params import WorkspaceParams
from apf_planner.obstacle_registry import ObstacleRegistry

# --- the goal's workspace box --------------------------------------------------------------


def test_the_workspace_defaults_are_a_site_1_km_across_and_120_m_high() -> None:
    box = WorkspaceParams()
    assert (box.half_width_m, box.max_altitude_m) == (500.0, 120.0)
    assert box.refusal(np.array([499.0, -499.0, 119.0])) == ''
    assert box.refusal(np.array([0.0, 0.0, -3.0])) == ''  # the ground is another rule's


@pytest.mark.parametrize(('goal', 'words'), [
    ((1e12, 0.0, 2.0), ['goal x 1e+12 m', '[-500, 500] m', 'workspace.half_width_m']),
    ((0.0, -500.5, 2.0), ['goal y -500.5 m', '[-500, 500] m']),
    ((1e308, 0.0, 2.0), ['goal x 1e+308 m']),
    ((0.0, 0.0, 120.5), ['goal z 120.5 m', 'ceiling 120 m', 'workspace.max_altitude_m']),
])
def test_a_goal_outside_the_workspace_is_refused_naming_field_value_and_bound(
        goal: tuple[float, float, float], words: list[str]) -> None:
    reason = WorkspaceParams().refusal(np.array(goal))
    assert all(w in reason for w in words), reason


def test_the_workspace_parameters_are_range_checked() -> None:
    with pytest.raises(ParameterValueError, match='workspace.half_width_m must lie in'):
        WorkspaceParams(half_width_m=0.0)
    assert WorkspaceParams(half_width_m=50.0).refusal(np.array([60.0, 0.0, 1.0]))


# --- obstacle markers ------------------------------------------------------------------------


def marker(kind: int = Marker.SPHERE, centre: tuple[float, float, float] = (1.0, 2.0, 2.0),
           size: float = 1.0) -> Marker:
    m = Marker()
    m.header.frame_id = names.WORLD_FRAME
    m.type, m.action = kind, Marker.ADD
    m.pose.position.x, m.pose.position.y, m.pose.position.z = centre
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = size
    return m


def prism(points: int, radius: float = 1.0) -> Marker:
    m = marker(Marker.LINE_STRIP, centre=(0.0, 0.0, 2.0), size=2.0)
    m.scale.x = 0.05
    m.points = [Point(x=radius * math.cos(2 * math.pi * k / points),
                      y=radius * math.sin(2 * math.pi * k / points)) for k in range(points)]
    return m


@pytest.mark.parametrize(('m', 'words'), [
    (marker(centre=(2e4, 0.0, 0.0)), ['marker pose.position', '20000 m from the origin',
                                      'bound is 10000 m']),
    (marker(size=1500.0), ['marker scale 1500 m exceeds the bound 1000 m']),
    (marker(Marker.CYLINDER, size=2000.0), ['exceeds the bound 1000 m']),
    (prism(obstacle_markers.MAX_PRISM_VERTICES + 2), ['258 points', 'bound is 256 vertices']),
    (prism(8, radius=600.0), ['LINE_STRIP prism span', 'exceeds the bound 1000 m']),
    (prism(8, radius=20_000.0), ['LINE_STRIP prism vertex', 'bound is 10000 m']),
])
def test_absurd_markers_are_refused_naming_field_value_and_bound(m: Marker,
                                                                words: list[str]) -> None:
    with pytest.raises(ValueError) as err:
        obstacle_markers.spec_from_marker(m)
    assert all(w in str(err.value) for w in words), str(err.value)


def test_markers_within_the_bounds_are_obstacles() -> None:
    obstacle_markers.spec_from_marker(marker(centre=(9000.0, 0.0, 0.0), size=999.0))
    obstacle_markers.spec_from_marker(prism(obstacle_markers.MAX_PRISM_VERTICES))
    obstacle_markers.spec_from_marker(marker(Marker.CYLINDER, size=1.0))  # a 200 m pole fits
    pole = marker(Marker.CYLINDER)
    pole.scale.z = obstacle_markers.UNBOUNDED_HEIGHT_M
    obstacle_markers.spec_from_marker(pole)


def test_an_oversized_array_is_refused_whole_and_unread() -> None:
    bound = obstacle_markers.MAX_MARKERS_PER_ARRAY
    registry = ObstacleRegistry()
    assert registry.apply(MarkerArray(markers=[marker()])) == []
    big = MarkerArray(markers=[marker(centre=(float(i), 0.0, 2.0)) for i in range(bound + 1)])
    rejected = registry.apply(big)
    assert len(rejected) == 1 and rejected[0].whole_array
    assert str(rejected[0]) == (f'obstacles array refused whole: obstacles markers: '
                                f'{bound + 1} markers exceeds the bound {bound}')
    assert len(registry) == 1  # kept the last valid obstacles
    data = serialize_message(big)
    assert serialized.marker_count(data) == bound + 1
    with pytest.raises(ValueError, match=f'{bound + 1} markers exceeds the bound {bound}'):
        serialized.marker_array_from_serialized(data)
    at_bound = MarkerArray(markers=big.markers[:bound])
    assert len(serialized.marker_array_from_serialized(serialize_message(at_bound)).markers) \
        == bound


# --- setpoints -------------------------------------------------------------------------------


def twist(vx: float, vy: float = 0.0, wz: float = 0.0) -> TwistStamped:
    msg = conv.twist_from_velocity(np.array([vx, vy, 0.0]), wz, conv.s_to_stamp(1.0))
    return msg


def test_setpoints_beyond_the_bounds_are_refused() -> None:
    vmax, wmax = conv.MAX_SETPOINT_SPEED_M_S, conv.MAX_SETPOINT_YAW_RATE_RAD_S
    assert (vmax, wmax) == (20.0, 10.0)
    v, w = conv.velocity_from_twist(twist(12.0, 16.0, 10.0), vmax, wmax)  # |v| = 20: inside
    assert v.tolist() == [12.0, 16.0, 0.0] and w == 10.0
    with pytest.raises(ValueError, match=r'twist.linear speed 20\.01 m/s exceeds the bound '
                                         r'20 m/s'):
        conv.velocity_from_twist(twist(20.01), vmax, wmax)
    with pytest.raises(ValueError, match=r'twist.angular.z -10\.5 rad/s exceeds the bound '
                                         r'10 rad/s'):
        conv.velocity_from_twist(twist(1.0, wz=-10.5), vmax, wmax)
    conv.velocity_from_twist(twist(1e6))  # no bound given: only finiteness


# --- rotor commands --------------------------------------------------------------------------


def test_rotor_commands_saturate_within_the_bound_and_are_refused_beyond_it() -> None:
    v = QuadrotorParams()
    lo, hi = v.min_rotor_speed_rad_s, v.max_rotor_speed_rad_s
    ok, clipped = conv.bounded_rotor_speeds(np.array([500.0, 600.0, 700.0, 800.0]), lo, hi)
    assert ok.tolist() == [500.0, 600.0, 700.0, 800.0] and not clipped
    ok, clipped = conv.bounded_rotor_speeds(np.array([500.0, 1500.0, 2000.0, 0.0]), lo, hi)
    assert ok.tolist() == [500.0, hi, hi, 0.0] and clipped  # as an ESC saturates
    with pytest.raises(ValueError, match=r'rotor_3 -1 rad/s is negative'):
        conv.bounded_rotor_speeds(np.array([500.0, 500.0, -1.0, 500.0]), lo, hi)
    with pytest.raises(ValueError, match=r'rotor_4 2000\.5 rad/s exceeds the bound 2000 rad/s '
                                         r'\(2 x the rotor limit 1000 rad/s\)'):
        conv.bounded_rotor_speeds(np.array([500.0, 500.0, 500.0, 2000.5]), lo, hi)


# --- the hostile catalogue is all refused ----------------------------------------------------


def test_every_message_of_the_hostile_catalogue_is_refused() -> None:
    cat = catalogue()
    box = WorkspaceParams()
    for goal in cat[names.GOAL_POSE]:
        try:
            g = conv.goal_from_pose(goal)  # type: ignore[arg-type]
        except ValueError:
            continue
        assert box.refusal(g), g
    for array in cat[names.OBSTACLES]:
        rejected = ObstacleRegistry().apply(array)  # type: ignore[arg-type]
        assert rejected and (rejected[0].whole_array or
                             len(rejected) == len(array.markers)), rejected  # type: ignore
    for setpoint in cat[names.CMD_VEL]:
        with pytest.raises(ValueError):
            conv.velocity_from_twist(setpoint, conv.MAX_SETPOINT_SPEED_M_S,  # type: ignore
                                     conv.MAX_SETPOINT_YAW_RATE_RAD_S)
    v = QuadrotorParams()
    for rotors in cat[names.CMD_ROTOR_SPEEDS]:
        with pytest.raises(ValueError):
            data = serialize_message(rotors)
            _, speeds = serialized.rotor_speeds_from_serialized(data)
            conv.bounded_rotor_speeds(speeds, v.min_rotor_speed_rad_s, v.max_rotor_speed_rad_s)


# --- the rate-limited refusal log ------------------------------------------------------------


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_the_second_identical_refusal_within_a_second_is_suppressed_and_counted() -> None:
    lines: list[str] = []
    clock = Clock()
    log = ThrottledLog(lines.append, clock=clock)
    assert log.refuse('goal_pose', 'workspace', 'goal refused: x 1e12')
    clock.t += 0.5
    assert not log.refuse('goal_pose', 'workspace', 'goal refused: x 2e12')
    assert not log.refuse('goal_pose', 'workspace', 'goal refused: x 3e12')
    assert log.refuse('goal_pose', 'frame', 'goal refused: frame map')  # another reason
    assert log.refuse('cmd_vel', 'workspace', 'setpoint refused')  # another source
    clock.t += 0.6
    assert log.refuse('goal_pose', 'workspace', 'goal refused: x 4e12')
    assert lines == ['goal refused: x 1e12', 'goal refused: frame map', 'setpoint refused',
                     'goal refused: x 4e12 (2 more like it suppressed since the last such line)']
    assert log.counts == {'goal_pose': 5, 'cmd_vel': 1} and log.total == 6
    clock.t += 1.0
    assert log.refuse('goal_pose', 'workspace', 'again')
    assert lines[-1] == 'again'  # nothing suppressed since the last line


def test_the_keys_are_bounded_and_reasons_ignore_values() -> None:
    lines: list[str] = []
    log = ThrottledLog(lines.append, clock=Clock())
    for k in range(MAX_KEYS + 50):
        log.refuse('obstacles', f'reason {k}', f'line {k}')
    assert len(lines) == MAX_KEYS + 1  # the overflow shares one key per source
    assert log.counts['obstacles'] == MAX_KEYS + 50
    assert reason_key("marker ns='x' id=3 at [1e12, nan, 2.0] 5 m") == \
        reason_key("marker ns='y' id=-7 at [0.0, 1.0, 2.0] -inf m")
    assert reason_key('speed 25 m/s') != reason_key('yaw rate 25 rad/s')
    with pytest.raises(ValueError, match='period_s must be > 0'):
        ThrottledLog(lines.append, period_s=0.0)
