"""The planner's obstacle registry (``apf_planner.obstacle_registry``): marker actions, rejections,
the change counter, packing in order, and the velocity estimate of moving markers
(docs/design.md §2)."""

import math

from marker_fixtures import NS, valid_marker
import numpy as np
import pytest
from visualization_msgs.msg import Marker, MarkerArray

from apf_msgs_py import conversions as conv
from apf_msgs_py import names
from apf_msgs_py import obstacle_markers as om
from apf_msgs_py.core import obstacles as geo
from apf_planner import obstacle_registry

STAMP = conv.s_to_stamp(12.5)
SQUARE_XY = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (0.0, 1.0)]
L_SHAPE_XY = [(0.0, 0.0), (3.0, 0.0), (3.0, 1.0), (1.0, 1.0), (1.0, 3.0), (0.0, 3.0)]
BOUNDED_SPECS = {
    'sphere': geo.sphere((1.0, -2.0, 3.0), 0.75),
    'bounded cylinder': geo.cylinder((-1.0, 4.0), 0.4, 0.5, 6.0),
    'box with yaw': geo.box((2.0, 1.0, 1.5), (2.0, 1.0, 3.0), np.deg2rad(35.0)),
    'convex prism': geo.prism(SQUARE_XY, 0.0, 4.0),
    'non-convex prism': geo.prism(L_SHAPE_XY, -1.0, 5.0),
}
"""The same obstacles as the marker tests of test_interface.py."""
ROW_COLS = [c for c in range(geo.OBSTACLE_COLS) if c != geo.COL_VSTART]


# --- ObstacleRegistry ----------------------------------------------------------------------------

def add(spec: geo.ObstacleSpec, marker_id: int, ns: str = NS) -> Marker:
    return om.marker_from_spec(spec, ns, marker_id, STAMP)


def action(act: int, marker_id: int = 0, ns: str = NS) -> Marker:
    m = Marker()
    m.header.frame_id = names.WORLD_FRAME
    m.ns, m.id, m.action = ns, marker_id, act
    return m


def test_registry_add_modify_delete_deleteall():
    reg = obstacle_registry.ObstacleRegistry()
    assert len(reg) == 0 and len(reg.obstacle_set()) == 0
    sphere, cyl = BOUNDED_SPECS['sphere'], BOUNDED_SPECS['bounded cylinder']
    box, prism = BOUNDED_SPECS['box with yaw'], BOUNDED_SPECS['convex prism']

    assert reg.apply(MarkerArray(markers=[add(sphere, 0), add(cyl, 1), add(sphere, 0, 'b')])) == []
    assert reg.keys() == [(NS, 0), (NS, 1), ('b', 0)]

    modify = add(box, 1)
    modify.action = Marker.MODIFY
    assert reg.apply(MarkerArray(markers=[modify, add(prism, 0)])) == []
    assert reg.keys() == [(NS, 0), (NS, 1), ('b', 0)]  # replaced in place
    kinds = reg.obstacle_set().rows[:, geo.COL_KIND].tolist()
    assert kinds == [geo.KIND_PRISM, geo.KIND_BOX, geo.KIND_SPHERE]

    assert reg.apply(MarkerArray(markers=[action(Marker.DELETE, 1)])) == []
    assert reg.keys() == [(NS, 0), ('b', 0)]

    assert reg.apply(MarkerArray(markers=[action(Marker.DELETEALL), add(cyl, 9)])) == []
    assert reg.keys() == [(NS, 9)]  # DELETEALL then the rest of the array
    assert reg.apply(MarkerArray(markers=[action(Marker.DELETEALL)])) == []
    assert len(reg) == 0 and len(reg.obstacle_set()) == 0


def test_registry_rejections_do_not_stop_the_array():
    reg = obstacle_registry.ObstacleRegistry()
    arrow = valid_marker(Marker.ARROW)
    arrow.ns, arrow.id = 'bad', 42
    tilted = add(BOUNDED_SPECS['box with yaw'], 43, 'bad')
    tilted.pose.orientation = conv.quaternion_from_euler(np.deg2rad(20.0), 0.0, 0.0)
    unknown_action = action(1, 44, 'bad')  # 1 is the retired DEPRECATED action
    array = MarkerArray(markers=[add(BOUNDED_SPECS['sphere'], 0), arrow, tilted,
                                 unknown_action, add(BOUNDED_SPECS['convex prism'], 1)])
    rejected = reg.apply(array)
    assert reg.keys() == [(NS, 0), (NS, 1)]
    assert [(r.ns, r.id) for r in rejected] == [('bad', 42), ('bad', 43), ('bad', 44)]
    assert 'not an obstacle' in rejected[0].reason
    assert 'upright' in rejected[1].reason
    assert 'unknown marker action 1' in rejected[2].reason
    assert "ns='bad' id=42" in str(rejected[0])


def test_registry_refused_modify_keeps_the_old_obstacle():
    reg = obstacle_registry.ObstacleRegistry()
    reg.apply(MarkerArray(markers=[add(BOUNDED_SPECS['sphere'], 0)]))
    version = reg.version
    bad = add(BOUNDED_SPECS['sphere'], 0)
    bad.scale.x = math.nan
    assert len(reg.apply(MarkerArray(markers=[bad]))) == 1
    assert reg.version == version
    np.testing.assert_array_equal(reg.obstacle_set().rows[0], BOUNDED_SPECS['sphere'].row)


def test_registry_version_counts_changes_only():
    reg = obstacle_registry.ObstacleRegistry()
    specs = [BOUNDED_SPECS['sphere'], BOUNDED_SPECS['non-convex prism']]
    assert reg.version == 0
    reg.apply(MarkerArray())
    reg.apply(MarkerArray(markers=[action(Marker.DELETEALL)]))
    reg.apply(MarkerArray(markers=[action(Marker.DELETE, 3)]))
    assert reg.version == 0

    reg.apply(om.marker_array_from_specs(specs, STAMP))
    assert reg.version == 1
    first = reg.obstacle_set()
    # The same array again (e.g. through the other durability's subscription): no change.
    reg.apply(om.marker_array_from_specs(specs, STAMP))
    reg.apply(MarkerArray(markers=[add(specs[0], 0, 'world')]))
    assert reg.version == 1
    assert reg.obstacle_set() is first

    reg.apply(MarkerArray(markers=[action(Marker.DELETE, 3, 'world')]))  # not there
    assert reg.version == 1
    reg.apply(MarkerArray(markers=[action(Marker.DELETE, 0, 'world')]))
    assert reg.version == 2
    reg.apply(MarkerArray(markers=[add(BOUNDED_SPECS['box with yaw'], 0, 'world')]))
    assert reg.version == 3
    reg.apply(MarkerArray(markers=[action(Marker.DELETEALL)]))
    assert reg.version == 4
    assert len(reg.obstacle_set()) == 0


def test_registry_obstacle_set_packs_in_order():
    reg = obstacle_registry.ObstacleRegistry()
    specs = [BOUNDED_SPECS['convex prism'], BOUNDED_SPECS['sphere'],
             BOUNDED_SPECS['non-convex prism'], BOUNDED_SPECS['bounded cylinder']]
    reg.apply(om.marker_array_from_specs(specs, STAMP))
    obs = reg.obstacle_set()
    assert len(obs) == len(specs)
    np.testing.assert_array_equal(obs.rows[:, geo.COL_KIND], [s.kind for s in specs])
    for row, spec in zip(obs.rows, specs, strict=True):
        np.testing.assert_allclose(row[ROW_COLS], spec.row[ROW_COLS], atol=1e-12)
    n_square = len(SQUARE_XY)
    assert obs.rows[2, geo.COL_VSTART] == n_square  # after the first prism's vertices
    np.testing.assert_allclose(obs.vertices[:n_square], specs[0].vertices)
    np.testing.assert_allclose(obs.vertices[n_square:], specs[2].vertices)


# --- velocity estimate of moving markers ---------------------------------------------------


def _moving_array(t_s: float, x_m: float, radius_m: float = 0.5) -> MarkerArray:
    specs = [geo.sphere((x_m, 0.0, 2.0), radius_m), geo.cylinder((5.0, 5.0), 0.3)]
    return om.marker_array_from_specs(specs, conv.s_to_stamp(t_s))


def test_registry_estimates_velocity_from_successive_updates():
    reg = obstacle_registry.ObstacleRegistry()
    assert reg.apply(_moving_array(1.0, 0.0)) == []
    assert not reg.obstacle_set().moving
    reg.apply(_moving_array(1.1, 0.08))
    rows = reg.obstacle_set().rows
    np.testing.assert_allclose(rows[0, geo.COL_VX:geo.COL_VZ + 1], (0.8, 0.0, 0.0))
    np.testing.assert_array_equal(rows[1, geo.COL_VX:geo.COL_VZ + 1], (0.0, 0.0, 0.0))
    # The same sample again (the other durability's subscription) keeps the estimate.
    version = reg.version
    reg.apply(_moving_array(1.1, 0.08))
    assert reg.version == version
    assert reg.obstacle_set().rows[0, geo.COL_VX] == pytest.approx(0.8)
    # Extrapolated to the planner's time, at most MAX_EXTRAPOLATION_S ahead.
    at = reg.obstacle_set_at(1.35)
    assert at.rows[0, geo.COL_CX] == pytest.approx(0.08 + 0.8 * 0.25)
    assert at.rows[1, geo.COL_CX] == pytest.approx(5.0)
    late = reg.obstacle_set_at(100.0)
    assert late.rows[0, geo.COL_CX] == pytest.approx(
        0.08 + 0.8 * obstacle_registry.MAX_EXTRAPOLATION_S)


def test_registry_resets_velocity_when_the_shape_changes():
    reg = obstacle_registry.ObstacleRegistry()
    reg.apply(_moving_array(1.0, 0.0))
    reg.apply(_moving_array(1.1, 0.08))
    reg.apply(_moving_array(1.2, 0.16, radius_m=0.7))
    assert not reg.obstacle_set().moving
