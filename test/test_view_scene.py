"""The live view's scene without a server: obstacles, vehicles, arrows, time series, the readers
of the graph's messages, and the Foxglove messages they become (apf_view.core, apf_view.inputs,
apf_view.scene_messages, apf_view.topics)."""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from visualization_msgs.msg import Marker, MarkerArray

from apf_msgs_py import names
from apf_msgs_py.core import obstacles as geo
from apf_msgs_py.core.vehicle import IPHI, IPSI, ITHETA, IVX, IX, STATE_SIZE
from apf_msgs_py.obstacle_markers import marker_array_from_specs
from apf_msgs_py.point_clouds import cloud_from_points
from apf_view import inputs, scene_messages, topics
from apf_view.core import scene as sc
from apf_view.core.series import packed_fields, status_goal, telemetry
from apf_view.node import next_tick

WORLD = geo.ObstacleSet.of([
    geo.cylinder([1.0, 2.0], 0.5),                        # unbounded pole
    geo.sphere([3.0, -1.0, 2.0], 0.7),
    geo.box([-2.0, 0.0, 1.0], [1.0, 2.0, 2.0], 0.4),
    geo.prism([[0, 0], [2, 0], [2, 1], [1, 0.4], [0, 1]], 0.5, 3.0),   # not convex
    geo.cylinder([5.0, 5.0], 0.3, 20.0, 30.0),            # above the display band
])


def rotate_x(q):
    return sc.rotate(q, np.array([1.0, 0.0, 0.0]))


# --- rotations and arrows ------------------------------------------------------------------------

@pytest.mark.parametrize('direction', [(1, 0, 0), (0, 1, 0), (0, 0, -1), (-1, 0, 0),
                                       (0.3, -2.0, 0.5), (-1, 1e-9, 0)])
def test_quaternion_of_direction_turns_x_onto_the_direction(direction):
    d = np.array(direction, dtype=float)
    q = sc.quaternion_of_direction(d)
    assert math.isclose(sum(c * c for c in q), 1.0, rel_tol=1e-12)
    np.testing.assert_allclose(rotate_x(q), d / np.linalg.norm(d), atol=1e-9)


def test_quaternion_of_euler_is_the_contract_s():
    from apf_msgs_py.conversions import quaternion_from_euler
    for roll, pitch, yaw in [(0.1, -0.2, 2.5), (0.0, 0.0, -3.0), (0.5, 0.4, 0.3)]:
        q = quaternion_from_euler(roll, pitch, yaw)
        assert sc.quaternion_of_euler(roll, pitch, yaw) == (q.x, q.y, q.z, q.w)


def test_arrow_spans_the_vector_and_short_ones_are_left_out():
    a = sc.arrow(np.array([1.0, 2.0, 3.0]), np.array([0.0, 2.0, 0.0]), (1, 0, 0, 1), 0.05, 0.1)
    assert a is not None
    assert a.pose.position == (1.0, 2.0, 3.0)
    assert math.isclose(a.shaft_length + a.head_length, 2.0)
    np.testing.assert_allclose(rotate_x(a.pose.orientation), [0, 1, 0], atol=1e-12)
    assert sc.arrow(np.zeros(3), np.full(3, 1e-5), (1, 0, 0, 1), 0.05, 0.1) is None
    assert sc.arrow(np.zeros(3), np.array([np.nan, 0, 0]), (1, 0, 0, 1), 0.05, 0.1) is None


# --- obstacles -----------------------------------------------------------------------------------

def test_obstacles_are_drawn_with_their_shapes_in_the_display_band():
    entities = sc.obstacle_entities(WORLD, 7, 0.0, 10.0, 'odom')
    # The last one lies above the band: not drawn. Ids are indices in the set.
    assert [e.id for e in entities] == ['obstacle/0', 'obstacle/1', 'obstacle/2', 'obstacle/3']
    assert all(e.frame_id == 'odom' and e.t_ns == 7 for e in entities)
    pole, ball, box, prism = (e.shapes[0] for e in entities)
    assert isinstance(pole, sc.Cylinder)
    assert pole.pose.position == (1.0, 2.0, 5.0) and pole.size == (1.0, 1.0, 10.0)
    assert isinstance(ball, sc.Ball) and ball.size == (1.4, 1.4, 1.4)
    assert ball.pose.position == (3.0, -1.0, 2.0)
    assert isinstance(box, sc.Box) and box.size == (1.0, 2.0, 2.0)
    np.testing.assert_allclose(rotate_x(box.pose.orientation), [math.cos(0.4), math.sin(0.4), 0])
    assert isinstance(prism, sc.Triangles)


def test_a_point_obstacle_is_drawn_thin_but_visible():
    shape = sc.obstacle_shape(geo.ObstacleSet.of([geo.cylinder([0.0, 0.0], 0.0)]), 0, 0, 5,
                              sc.OBSTACLE_COLOR)
    assert isinstance(shape, sc.Cylinder)
    assert shape.size[:2] == (sc.POINT_DIAMETER_M, sc.POINT_DIAMETER_M)


def test_prism_surface_is_closed_and_covers_the_polygon():
    poly = WORLD.vertices[0:5]
    tris = sc.prism_triangles(poly, 0.5, 3.0).reshape(-1, 3, 3)
    k = len(poly)
    assert len(tris) == 2 * k + 2 * (k - 2)
    # Each cap's triangles cover the polygon's area exactly (a non-convex one: ear clipping).
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    caps = [t for t in tris if np.ptp(t[:, 2]) == 0.0]
    top = [t for t in caps if t[0, 2] == 3.0]
    def cross(a, b):
        return a[0] * b[1] - a[1] * b[0]
    tri_area = sum(0.5 * abs(cross(t[1] - t[0], t[2] - t[0])) for t in top)
    assert math.isclose(tri_area, area, rel_tol=1e-12)
    # Every edge of a closed surface is shared by exactly two triangles.
    edges: dict[tuple, int] = {}
    for t in tris:
        for i in range(3):
            e = tuple(sorted((tuple(t[i]), tuple(t[(i + 1) % 3]))))
            edges[e] = edges.get(e, 0) + 1
    assert set(edges.values()) == {2}


def test_moving_obstacles_have_their_own_colour():
    moving = geo.ObstacleSet.of([geo.with_velocity(geo.sphere([0, 0, 1], 0.5), [1, 0, 0]),
                                 geo.sphere([3, 0, 1], 0.5)])
    a, b = sc.obstacle_entities(moving, 0, 0, 10, 'odom')
    assert a.shapes[0].color == sc.MOVING_OBSTACLE_COLOR
    assert b.shapes[0].color == sc.OBSTACLE_COLOR


def test_ground_covers_obstacles_and_vehicles_with_a_margin():
    low, high = sc.footprint(WORLD, np.array([[10.0, -8.0, 2.0]]))
    assert low.tolist() == [-2.0, -8.0] and high.tolist() == [10.0, 5.0]
    ground = sc.ground_entity(low, high, -1.0, 0, 'odom').shapes[0]
    assert isinstance(ground, sc.Box)
    assert ground.pose.position[2] + 0.5 * ground.size[2] == pytest.approx(-1.0)
    assert ground.size[0] == pytest.approx(12.0 + 2 * sc.GROUND_MARGIN_M)


# --- vehicles and series -------------------------------------------------------------------------

def state_at(position, euler=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0)):
    s = np.zeros(STATE_SIZE)
    s[IX:IX + 3] = position
    s[IPHI], s[ITHETA], s[IPSI] = euler
    s[IVX:IVX + 3] = velocity
    return s


def test_body_sits_at_the_vehicle_pose_and_points_its_heading():
    s = state_at([1.0, 2.0, 3.0], (0.0, 0.0, 0.5 * math.pi))
    shapes = sc.body_shapes(s, 0.315, 0.48)
    arms = [x for x in shapes if isinstance(x, sc.Box)]
    assert len(arms) == 2 and all(a.pose.position == (1.0, 2.0, 3.0) for a in arms)
    safety = next(x for x in shapes if isinstance(x, sc.Ball))
    assert safety.size == (0.96, 0.96, 0.96)
    heading = next(x for x in shapes if isinstance(x, sc.Arrow))
    np.testing.assert_allclose(rotate_x(heading.pose.orientation), [0, 1, 0], atol=1e-12)
    assert sc.vehicle_pose(s).orientation == arms[0].pose.orientation


def test_telemetry_from_state_status_and_rotors():
    s = state_at([1.0, 2.0, 2.0], velocity=(3.0, 4.0, 0.0))
    status = {'state': 'TRACKING', 'method': 'robust', 'clearance_m': '0.7500',
              'goal': '1.0000 2.0000 5.0000', 'robust_mode': 'field'}
    t = telemetry(1_500_000_000, s, status, np.array([900.0, 901.0, 902.0, 903.0]))
    assert t == {'t_s': 1.5, 'position_m': [1.0, 2.0, 2.0], 'speed_m_s': 5.0,
                 'distance_to_goal_m': 3.0, 'clearance_m': 0.75,
                 'rotor_speeds_rad_s': [900.0, 901.0, 902.0, 903.0], 'state': 'TRACKING',
                 'method': 'robust', 'robust_mode': 'field'}
    empty = telemetry(0, s, {'clearance_m': 'nan', 'goal': ''}, None)
    assert empty['clearance_m'] is None and empty['distance_to_goal_m'] is None
    assert empty['rotor_speeds_rad_s'] is None and empty['state'] == ''
    assert status_goal({'goal': '1 nan 2'}) is None


def test_packed_fields_map_point_field_types_and_refuse_what_does_not_fit():
    assert packed_fields([('x', 0, 7, 1), ('y', 4, 7, 1), ('z', 8, 7, 1)], 12) == [
        ('x', 0, 7), ('y', 4, 7), ('z', 8, 7)]
    assert packed_fields([('i', 0, 2, 1), ('n', 1, 1, 2)], 4) == [('i', 0, 1), ('n0', 1, 2),
                                                                   ('n1', 2, 2)]
    with pytest.raises(ValueError, match='does not fit'):
        packed_fields([('x', 10, 7, 1)], 12)
    with pytest.raises(ValueError, match='unknown datatype'):
        packed_fields([('x', 0, 42, 1)], 12)


def test_next_tick_is_the_next_multiple():
    assert next_tick(0, 20) == 20 and next_tick(19, 20) == 20 and next_tick(20, 20) == 40


def test_topics_and_frames_of_one_and_several_vehicles():
    assert topics.vehicle_labels(0) == ['']
    assert topics.vehicle_labels(3) == ['uav1', 'uav2', 'uav3']
    with pytest.raises(ValueError):
        topics.vehicle_labels(1)
    assert topics.vehicle_topic('', topics.SCAN) == '/scan'
    assert topics.vehicle_topic('uav2', topics.SCAN) == '/uav2/scan'
    assert topics.body_frame('') == names.BODY_FRAME == 'base_link'
    assert topics.body_frame('uav2') == 'uav2/base_link'
    assert topics.ros_topic('', names.ODOM) == 'odom'
    assert topics.ros_topic('uav1', names.ODOM) == '/uav1/odom'


# --- readers of the graph's messages -------------------------------------------------------------

def test_obstacle_table_reads_the_simulator_s_markers_back():
    specs = [geo.cylinder([1.0, 2.0], 0.5), geo.sphere([3.0, -1.0, 2.0], 0.7),
             geo.box([-2.0, 0.0, 1.0], [1.0, 2.0, 2.0], 0.4)]
    table = inputs.ObstacleTable()
    assert table.apply(marker_array_from_specs(specs, Time())) == []
    rows = table.obstacles.rows
    assert len(rows) == 3
    np.testing.assert_allclose(rows[:, geo.COL_CX:geo.COL_CZ + 1][1], [3.0, -1.0, 2.0])
    # DELETE one, refuse a bad one, keep the rest.
    bad = Marker(action=Marker.ADD, type=Marker.SPHERE, ns='x', id=1)
    bad.header.frame_id = 'map'
    gone = Marker(action=Marker.DELETE, ns='world', id=0)
    refused = table.apply(MarkerArray(markers=[gone, bad]))
    assert len(refused) == 1 and 'map' in refused[0].reason
    assert len(table.obstacles) == 2
    many = MarkerArray(markers=[Marker()] * 1001)
    assert table.apply(many)[0].whole_array and len(table.obstacles) == 2


def test_plan_shapes_from_planner_markers():
    arrow = Marker(type=Marker.ARROW, action=Marker.ADD, ns='command',
                   points=[Point(x=1.0, y=1.0, z=2.0), Point(x=1.0, y=3.0, z=2.0)])
    arrow.header.frame_id = 'odom'
    arrow.scale.x, arrow.scale.y = 0.05, 0.12
    goal = Marker(type=Marker.SPHERE, action=Marker.ADD, ns='goal')
    goal.header.frame_id = 'odom'
    goal.pose.position.x = 2.0
    goal.scale.x = goal.scale.y = goal.scale.z = 0.4
    text = Marker(type=Marker.TEXT_VIEW_FACING, action=Marker.ADD, text='TRACKING (new)')
    text.header.frame_id = 'odom'
    text.scale.z = 0.3
    ring = Marker(type=Marker.LINE_STRIP, action=Marker.ADD, ns='influence', id=3,
                  points=[Point(x=float(k), y=0.5, z=2.0) for k in range(5)])
    ring.header.frame_id = 'odom'
    ring.header.stamp = Time(sec=4, nanosec=7)
    ring.scale.x = 0.03
    ring.color.r, ring.color.a = 0.25, 0.5
    clear = Marker(action=Marker.DELETEALL)
    array = MarkerArray(markers=[clear, goal, arrow, text, ring])
    # Read from the bytes, field by field, as rclpy reads them.
    raw = inputs.read_markers(serialize_message(array), 100, 100)
    for r, m in zip(raw, array.markers, strict=True):
        assert (r.ns, r.id, r.type, r.action, r.frame_id, r.text) == (
            m.ns, m.id, m.type, m.action, m.header.frame_id, m.text)
        assert r.points.tolist() == [[p.x, p.y, p.z] for p in m.points]
        assert r.scale.tolist() == [m.scale.x, m.scale.y, m.scale.z]
        assert r.color == pytest.approx((m.color.r, m.color.g, m.color.b, m.color.a))
    t_ns, shapes = inputs.plan_shapes(serialize_message(array))
    assert t_ns == 4_000_000_007
    assert [type(s) for s in shapes] == [sc.Ball, sc.Arrow, sc.Label, sc.Polyline]
    assert shapes[3].points.tolist() == [[float(k), 0.5, 2.0] for k in range(5)]
    assert shapes[0].pose.position == (2.0, 0.0, 0.0) and shapes[0].size == (0.4, 0.4, 0.4)
    assert math.isclose(shapes[1].shaft_length + shapes[1].head_length, 2.0)
    assert shapes[2].text == 'TRACKING (new)'
    with pytest.raises(ValueError, match='at most'):
        inputs.plan_shapes(serialize_message(
            MarkerArray(markers=[Marker()] * (inputs.MAX_PLAN_MARKERS + 1))))
    with pytest.raises(ValueError, match='not a MarkerArray'):
        inputs.plan_shapes(serialize_message(array)[:-30])


def test_path_positions_from_bytes():
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    path = Path()
    path.header.frame_id = 'odom'
    for k in range(7):
        q = PoseStamped()
        q.header.frame_id = 'odom'
        q.pose.position.x, q.pose.position.y, q.pose.position.z = 0.5 * k, -1.0, 2.0 + k
        path.poses.append(q)
    pts = inputs.path_positions(serialize_message(path))
    assert pts.tolist() == [[0.5 * k, -1.0, 2.0 + k] for k in range(7)]
    assert len(inputs.path_positions(serialize_message(Path(header=path.header)))) == 0
    path.header.frame_id = 'map'
    with pytest.raises(ValueError, match='frame'):
        inputs.path_positions(serialize_message(path))


def test_status_values():
    msg = DiagnosticArray(status=[DiagnosticStatus(values=[KeyValue(key='state', value='IDLE')])])
    assert inputs.status_values(msg) == {'state': 'IDLE'}
    assert inputs.status_values(DiagnosticArray()) == {}


def test_cloud_keeps_the_simulator_s_bytes_and_refuses_the_unservable():
    pts = np.random.default_rng(1).normal(size=(1000, 3))
    msg = cloud_from_points(pts, Time(sec=3, nanosec=100))
    c = inputs.cloud(serialize_message(msg), 10_000)
    assert c.t_ns == 3_000_000_100 and c.frame_id == 'base_link' and c.count == 1000
    assert c.data == bytes(msg.data) and c.fields == scene_messages.XYZ_FIELDS
    with pytest.raises(ValueError, match='more than'):
        inputs.cloud(serialize_message(msg), 999)
    msg.is_bigendian = True
    with pytest.raises(ValueError, match='big-endian'):
        inputs.cloud(serialize_message(msg), 10_000)
    with pytest.raises(ValueError, match='not a serialized'):
        inputs.cloud(b'\x00\x01\x00\x00garbage', 10_000)


def test_map_cells_read_from_bytes_equal_the_message_s_points():
    pts = np.random.default_rng(2).uniform(-5, 5, size=(777, 3))
    m = Marker(type=Marker.CUBE_LIST, action=Marker.ADD, ns='planner_map',
               points=[Point(x=float(x), y=float(y), z=float(z)) for x, y, z in pts])
    m.header.frame_id = 'odom'
    m.header.stamp = Time(sec=12, nanosec=5)
    t_ns, cells = inputs.map_cells(serialize_message(MarkerArray(markers=[m])))
    assert t_ns == 12_000_000_005
    np.testing.assert_array_equal(cells, pts)
    assert len(inputs.map_cells(serialize_message(MarkerArray()))[1]) == 0
    m.header.frame_id = 'base_link'
    with pytest.raises(ValueError, match='frame'):
        inputs.map_cells(serialize_message(MarkerArray(markers=[m])))
    with pytest.raises(ValueError, match='not'):
        inputs.map_cells(b'\x07\x07garbage')
    with pytest.raises(ValueError):
        inputs.map_cells(serialize_message(MarkerArray(markers=[m]))[:40])


# --- the Foxglove messages -----------------------------------------------------------------------

def test_scene_entity_carries_every_shape():
    entity = sc.Entity('vehicle/body', 'odom', 1_250_000_000, (
        *sc.body_shapes(state_at([1, 2, 3]), 0.3, 0.5),
        sc.Polyline(np.zeros((3, 3)), 0.04, sc.PATH_COLOR),
        sc.Label(sc.Pose((0.0, 0.0, 1.0)), 'hi', 0.3, (1, 1, 1, 1)),
        *sc.obstacle_entities(WORLD, 0, 0, 10, 'odom')[3].shapes,
        *(e.shapes[0] for e in sc.obstacle_entities(WORLD, 0, 0, 10, 'odom')[:2])))
    update = scene_messages.scene_update([entity], 1_250_000_000, replace=True)
    assert update.encode()  # it serializes
    for e in sc.obstacle_entities(WORLD, 0, 0, 10, 'odom'):
        assert scene_messages.scene_entity(e).encode()


# --- the ready layout ----------------------------------------------------------------------------

@pytest.mark.parametrize(('label', 'name'), [('', 'layout.json'), ('uav1', 'layout_uav1.json')])
def test_the_committed_layout_is_the_generated_one(label, name):
    from pathlib import Path

    from apf_view.layout import layout, layout_json
    from apf_view.node import TELEMETRY_SCHEMA
    path = Path(__file__).resolve().parents[1] / 'docs' / 'foxglove' / name
    assert path.read_text() == layout_json(label), 'regenerate: python -m apf_view.layout'
    doc = layout(label)
    served = {topics.WORLD_TOPIC, topics.TF_TOPIC} | {
        topics.vehicle_topic(label, c) for c in topics.VEHICLE_CHANNELS}
    scene = doc['configById']['3D!apf_scene']
    assert set(scene['topics']) <= served and scene['followTf'] == topics.body_frame(label)
    keys = set(TELEMETRY_SCHEMA['properties'])
    for panel in doc['configById'].values():
        for series in panel.get('paths', []):
            topic, _, path = series['value'].partition('.')
            assert topic == topics.vehicle_topic(label, topics.TELEMETRY)
            assert path.split('[')[0] in keys
    # Every panel of the tree is configured, and every configured panel is in the tree.
    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node['first']) + \
            leaves(node['second'])
    assert sorted(leaves(doc['layout'])) == sorted(doc['configById'])
